"""The paper's closed-loop table: every method, 3 evaluation seeds.

    python -m cplanner_jax.evaluate --config configs/reproduce.py \
        [--config.data.path=...]

The default data is a 500-scenario generated validation split:

    python -m cplanner_jax.scenarios.generate --split validation \
        --num-scenarios 500 --seed 0 --out data_cache/suite/validation_500 \
        --workers 2

Trains nothing: each learned method reads the training workdir in its
`checkpoint`. A method whose checkpoint is absent gets a row marked 'not
run' (the paper-size rows need an accelerator to train). The demo-size
methods are trained at the CPU budget (`configs/cpu.py`: the demo's data
and schedule, 2,400 steps), three training seeds each:

    for s in 0 1 2; do
      python -m cplanner_jax.train --config configs/cpu.py:consistency \
          --config.seed=$s --workdir runs/cpu_consistency_seed$s
    done                  # and :mlp, :plant, :diffusion (runs/cpu_<kind>_seed$s)

Everything else is `configs/evaluate.py`'s protocol (IDM agents, 80 steps).
Outputs in `output_dir`: `<method>/seed_<s>/` (the evaluator's outputs; a
killed run restarted with the same command continues from the rows there),
`reproduce.json`, `reproduce.md` and `reproduction.json` (the schema of
`docs/results/reproduction.json`, with its command, commit and machine).
"""

import ml_collections

from cplanner_jax.configs import evaluate

# The common budget of the demo-size rows (configs/cpu.py).
CPU_BUDGET = ('small, configs/cpu.py: 2,400 steps x 64 scenarios x 1 '
              'frame of 4,000, every frame aggregated (2 CPU cores)')
# The reported split (owned here; training refuses to select on it).
DATA_PATH = 'data_cache/suite/validation_500/validation.tfrecord*'
# Training runs per learned demo-size row (`--config.seed`).
TRAINING_SEEDS = (0, 1, 2)
PAPER_BUDGET = 'paper size, 20 epochs x 256 (accelerator)'


def _method(policy: str, checkpoint: str = '', steps=None,
            num_candidates: int = 1, budget: str = '',
            size: str = 'demo', training_seeds=()) -> ml_collections.ConfigDict:
  method = ml_collections.ConfigDict()
  # A name of `cplanner_jax.methods` (the row's name is its key).
  method.policy = policy
  # With training_seeds, `checkpoint` holds '{training_seed}' and the row is
  # the mean ± std over those training runs.
  method.checkpoint = checkpoint
  method.training_seeds = tuple(training_seeds)
  method.steps = ml_collections.config_dict.placeholder(int)
  if steps is not None:
    method.steps = steps
  method.num_candidates = num_candidates
  # reproduce.json files of earlier runs of this table to read the row
  # from instead of evaluating it, several joining their training seeds
  # (`evaluation.reproduce.read_rows`); () = run it.
  method.results = ()
  method.budget = budget
  method.size = size  # 'reference' | 'demo' | 'paper'
  return method


def get_config() -> ml_collections.ConfigDict:
  config = evaluate.get_config()
  # The generated validation split of the docstring; any WOMD path works.
  config.data.path = DATA_PATH
  config.data.max_scenarios = 500
  config.seeds = (0, 1, 2)
  # Deterministic policies give the same rows at every seed: run once.
  config.skip_deterministic_seeds = True
  config.output_dir = 'out/reproduce'
  config.progress_bar = False
  # The rows of the table, in order (names of `methods`).
  config.table = ('expert', 'constant_velocity', 'plant', 'mlp_decoder',
                  'diffusion_dpm10', 'consistency_1step', 'paper_plant',
                  'paper_mlp_decoder', 'paper_diffusion_dpm10',
                  'paper_consistency_1step')
  config.methods = ml_collections.ConfigDict()
  m = config.methods
  m.expert = _method('expert', size='reference', budget='the log')
  m.constant_velocity = _method('constant_velocity', size='reference',
                                budget='none')
  # The demo-size rows: three training runs each, `configs/cpu.py:<kind>`
  # with `--config.seed=<training seed>` into runs/cpu_<kind>_seed<s>
  # (the docstring's loop); the row is the mean ± std over the runs.
  demo = dict(budget=CPU_BUDGET, training_seeds=TRAINING_SEEDS)
  m.plant = _method('plant', 'runs/cpu_plant_seed{training_seed}', **demo)
  m.mlp_decoder = _method('mlp', 'runs/cpu_mlp_seed{training_seed}', **demo)
  m.diffusion_dpm10 = _method(
      'diffusion', 'runs/cpu_diffusion_seed{training_seed}', steps=10,
      **demo)
  m.consistency_1step = _method(
      'consistency', 'runs/cpu_consistency_seed{training_seed}', steps=1,
      **demo)
  m.paper_plant = _method('plant', 'runs/plant', budget=PAPER_BUDGET,
                          size='paper')
  m.paper_mlp_decoder = _method('mlp', 'runs/mlp_decoder',
                                budget=PAPER_BUDGET, size='paper')
  m.paper_diffusion_dpm10 = _method('diffusion', 'runs/diffusion_planner',
                                    steps=10, budget=PAPER_BUDGET,
                                    size='paper')
  m.paper_consistency_1step = _method('consistency',
                                      'runs/consistency_planner', steps=1,
                                      budget=PAPER_BUDGET, size='paper')
  return config
