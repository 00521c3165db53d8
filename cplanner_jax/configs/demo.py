"""The CPU demo: a small ConsistencyPlanner trained on the generated suite.

    python -m cplanner_jax.train --config configs/demo.py --workdir runs/demo

On first use the trainer generates its data (`data.suite`): 4,000 training
scenarios of seed 0 in `data_cache/suite/train_4000` and the 200-scenario
selection split of validation seed 100 in `data_cache/suite/selection`,
what

    python -m cplanner_jax.scenarios.generate --split train \
        --num-scenarios 4000 --seed 0 --out data_cache/suite/train_4000 \
        --workers 2
    python -m cplanner_jax.scenarios.generate --split validation \
        --num-scenarios 200 --seed 100 --out data_cache/suite/selection \
        --workers 2

write; later runs find them there.

The 'small' planner (2 encoder layers of width 64, 2 DiT blocks of width 64)
with the paper's consistency loss and schedule, sized to train in about
15 minutes on 2 CPU cores (958 s measured for the consistency planner
beside a test run; 547-887 s before aggregation). Its own budget:
`num_train_steps` steps of `batch_size` scenarios x
`data.frames_per_scenario` frames from TRAIN_SCENARIOS generated training
scenarios, every sample a state the planner reached itself in 5 steps from
the log (`training.py`'s `data.aggregation`), labelled with the expert's
way back. With one frame per scenario, all of it aggregated, the perturbed
starts of `data.perturbation` (probability 0.5) are drawn for no sample;
they apply to frames beyond `aggregation.frames`. Checkpoints are selected on the
200-scenario selection split of validation seed 100 (`training.py`), never
on the validation seed 0 that `make demo` and the reproduction table
report. `demo.get_config('mlp')` (or 'plant', 'diffusion') trains a
baseline with the same data, steps and schedule:
`--config=configs/demo.py:mlp`. `configs/cpu.py` is the longer CPU budget
of the reproduction table.
The optimiser is AdamW on the warm-up + cosine schedule at a peak of 5e-4:
the top of the paper's range (2e-4 over its ~38k steps), since the demo
takes a few thousand steps; the demo's former 1e-3 (5x the paper's) was one
of the seed-dependent parts of the old recipe (issue 22).
"""

from cplanner_jax.configs import training

# The training split of the docstring's commands (generated training seed
# 0; about 10 minutes with 2 workers at 6-8 scenarios a second).
TRAIN_SCENARIOS = 4000
TRAIN_PATH = 'data_cache/suite/train_4000/train.tfrecord*'
# One frame per scenario: 64 x 4 samples ran at 126 samples/s beside the
# test suite here (2 s a step, 40 minutes for the run), so a step takes 64
# scenarios x 1 frame, four times the scenarios per sample of 4 frames.
# Plus about 5 minutes of dataset build (first run), compilation and 4
# validations of 200 scenarios.
DEMO_STEPS = 1200


def get_config(kind: str = 'consistency'):
  config = training.get_config(kind or 'consistency', 'small')
  # The token budget keeps the 64 nearest valid tokens (the generated
  # suite's p95 is 42 valid tokens a step): a third of the encoder's cost.
  config.planner.encoder.max_tokens = 64
  config.data.train_path = TRAIN_PATH
  config.batch_size = 64
  config.num_train_steps = DEMO_STEPS
  config.eval_every = DEMO_STEPS // 4
  config.checkpoint_every = DEMO_STEPS // 8
  config.log_every = 50
  config.optimizer.learning_rate = 5e-4
  config.data.suite.train_scenarios = TRAIN_SCENARIOS
  return config
