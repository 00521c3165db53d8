"""The CPU demo: a small ConsistencyPlanner trained on the generated suite.

    python -m cplanner_jax.train --config configs/demo.py --workdir runs/demo

On first use the trainer generates its data (`data.suite`): 600 training
and 100 validation scenarios of seed 0 in `data_cache/suite/`, what

    python -m cplanner_jax.data.generate --split train --num-scenarios 600 \
        --seed 0 --out data_cache/suite/train --workers 2
    python -m cplanner_jax.data.generate --split validation \
        --num-scenarios 100 --seed 0 --out data_cache/suite/validation \
        --workers 2

write; later runs find them there.

The 'small' planner (2 encoder layers of width 64, 2 DiT blocks of width 64)
with the paper's consistency loss and schedule, sized to train within 15
minutes on 2 CPU cores. Its own budget: `num_train_steps` steps of
`batch_size` scenarios x `data.frames_per_scenario` frames, AdamW on the
warm-up + cosine schedule at a peak of 5e-4: the top of the paper's range
(2e-4 over its ~38k steps), since the demo takes a few thousand steps; the
demo's former 1e-3 (5x the paper's) was one of the seed-dependent parts of
the old recipe (issue 22).
`demo.get_config('mlp')` (or 'plant', 'diffusion') trains a baseline with
the same data, steps and schedule: `--config=configs/demo.py:mlp`.
"""

from cplanner_jax.configs import training


def get_config(kind: str = 'consistency'):
  config = training.get_config(kind or 'consistency', 'small')
  # The token budget keeps the 64 nearest valid tokens (the generated
  # suite's p95 is 42 valid tokens a step): a third of the encoder's cost.
  config.planner.encoder.max_tokens = 64
  config.batch_size = 16
  config.data.frames_per_scenario = 4
  config.num_train_steps = 1000
  config.eval_every = 500
  config.checkpoint_every = 250
  config.log_every = 50
  config.optimizer.learning_rate = 5e-4
  config.validation.num_scenarios = 32
  config.data.suite.train_scenarios = 600
  config.data.suite.validation_scenarios = 100
  return config
