"""The CPU budget of the reproduction table: each method trained in at most
25 minutes on 2 CPU cores.

    python -m cplanner_jax.train --config configs/cpu.py --workdir runs/cpu_consistency
    python -m cplanner_jax.train --config configs/cpu.py:diffusion \
        --workdir runs/cpu_diffusion           # and :mlp, :plant

The demo's planner, data and selection split (`configs/demo.py`: the small
planner, batches of 64 scenarios x 4 frames from 4,000 generated training
scenarios, checkpoints selected on the 200-scenario selection split), run
for longer: STEPS steps (about 2.5 times the demo's), validated every quarter
of the run. The step count is one for every method, so that the table
compares methods at one budget; `STEPS` was sized on the slowest method's
step (diffusion, whose closed-loop validation also samples in 10 steps).
"""

from cplanner_jax.configs import demo

STEPS = 3000


def get_config(kind: str = 'consistency'):
  config = demo.get_config(kind or 'consistency')
  config.num_train_steps = STEPS
  config.eval_every = STEPS // 4
  config.checkpoint_every = STEPS // 8
  return config
