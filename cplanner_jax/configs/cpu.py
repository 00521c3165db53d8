"""The CPU budget of the reproduction table: each method trained in at most
25 minutes on 2 CPU cores.

    python -m cplanner_jax.train --config configs/cpu.py --workdir runs/cpu_consistency
    python -m cplanner_jax.train --config configs/cpu.py:diffusion \
        --workdir runs/cpu_diffusion           # and :mlp, :plant

The demo's planner, data and selection split (`configs/demo.py`: the small
planner, batches of 64 scenarios x 1 frame from 4,000 generated training
scenarios, checkpoints selected on the 200-scenario selection split), run
for longer: STEPS steps (twice the demo's), validated every quarter of
the run. One step count for every method, so that the table compares
methods at one budget. Not yet timed end to end: the demo's 1,200 steps are
the measured reference (`docs/training.md`); time the first 100 steps of a
method (the progress bar's samples/s) before a full table, and lower
`num_train_steps` for every method alike if it would pass 25 minutes.
"""

from cplanner_jax.configs import demo

STEPS = 2400


def get_config(kind: str = 'consistency'):
  config = demo.get_config(kind or 'consistency')
  config.num_train_steps = STEPS
  config.eval_every = STEPS // 4
  config.checkpoint_every = STEPS // 8
  return config
