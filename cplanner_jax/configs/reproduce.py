"""The paper's closed-loop table: every method, 3 evaluation seeds.

    python -m cplanner_jax.evaluate --config configs/reproduce.py \
        [--config.data.path=...]

The default data is a 500-scenario generated validation split:

    python -m cplanner_jax.data.generate --split validation \
        --num-scenarios 500 --seed 0 --out data_cache/suite/validation_500 \
        --workers 2

Trains nothing: each learned method reads the training workdir in its
`checkpoint`. A method whose checkpoint is absent gets a row marked 'not
run' (the paper-size rows need an accelerator to train). The demo-size
methods are trained with the same data, steps and schedule
(`configs/demo.py`, 1,000 steps of 16 scenarios x 4 frames):

    python -m cplanner_jax.train --config configs/demo.py --workdir runs/demo
    python -m cplanner_jax.train --config configs/demo.py:mlp \
        --workdir runs/demo_mlp           # and :plant, :diffusion

Everything else is `configs/evaluate.py`'s protocol (IDM agents, 80 steps).
Outputs in `output_dir`: `<method>/seed_<s>/` (the evaluator's outputs; a
killed run restarted with the same command continues from the rows there),
`reproduce.json` and `reproduce.md`.
"""

import ml_collections

from cplanner_jax.configs import evaluate

# The common budget of the demo-size rows (configs/demo.py).
DEMO_BUDGET = 'small, 1,000 steps x 16 scenarios x 4 frames (2 CPU cores)'
PAPER_BUDGET = 'paper size, 20 epochs x 256 (accelerator)'


def _method(policy: str, checkpoint: str = '', steps=None,
            num_candidates: int = 1, budget: str = '',
            size: str = 'demo', training_seeds=()) -> ml_collections.ConfigDict:
  method = ml_collections.ConfigDict()
  method.policy = policy
  # With training_seeds, `checkpoint` holds '{training_seed}' and the row is
  # the mean ± std over those training runs.
  method.checkpoint = checkpoint
  method.training_seeds = tuple(training_seeds)
  method.steps = ml_collections.config_dict.placeholder(int)
  if steps is not None:
    method.steps = steps
  method.num_candidates = num_candidates
  method.budget = budget
  method.size = size  # 'reference' | 'demo' | 'paper'
  return method


def get_config() -> ml_collections.ConfigDict:
  config = evaluate.get_config()
  # The generated validation split of the docstring; any WOMD path works.
  config.data.path = 'data_cache/suite/validation_500/validation.tfrecord*'
  config.data.max_scenarios = 500
  config.seeds = (0, 1, 2)
  # Deterministic policies give the same rows at every seed: run once.
  config.skip_deterministic_seeds = True
  config.output_dir = 'out/reproduce'
  config.progress_bar = False
  # The rows of the table, in order (names of `methods`).
  config.table = ('expert', 'constant_velocity', 'plant', 'mlp_decoder',
                  'diffusion_dpm10', 'consistency_1step',
                  'consistency_1step_perturbed', 'paper_plant',
                  'paper_mlp_decoder', 'paper_diffusion_dpm10',
                  'paper_consistency_1step')
  config.methods = ml_collections.ConfigDict()
  m = config.methods
  m.expert = _method('expert', size='reference', budget='the log')
  m.constant_velocity = _method('constant_velocity', size='reference',
                                budget='none')
  m.plant = _method('plant', 'runs/demo_plant', budget=DEMO_BUDGET)
  m.mlp_decoder = _method('mlp_decoder', 'checkpoints/demo_mlp',
                          budget=DEMO_BUDGET)
  m.diffusion_dpm10 = _method('diffusion', 'runs/demo_diffusion', steps=10,
                              budget=DEMO_BUDGET)
  m.consistency_1step = _method('consistency', 'checkpoints/demo', steps=1,
                                budget=DEMO_BUDGET)
  # Ablation: the demo planner trained on perturbed starts with expert
  # correction (--config.data.perturbation.probability=0.5).
  m.consistency_1step_perturbed = _method(
      'consistency', 'runs/demo_perturb', steps=1,
      budget=DEMO_BUDGET + ', perturbed starts (p 0.5)')
  m.paper_plant = _method('plant', 'runs/plant', budget=PAPER_BUDGET,
                          size='paper')
  m.paper_mlp_decoder = _method('mlp_decoder', 'runs/mlp_decoder',
                                budget=PAPER_BUDGET, size='paper')
  m.paper_diffusion_dpm10 = _method('diffusion', 'runs/diffusion_planner',
                                    steps=10, budget=PAPER_BUDGET,
                                    size='paper')
  m.paper_consistency_1step = _method('consistency',
                                      'runs/consistency_planner', steps=1,
                                      budget=PAPER_BUDGET, size='paper')
  return config
