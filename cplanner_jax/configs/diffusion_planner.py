"""The diffusion baseline: the same DiT network under EDM, DPM-Solver-10.

    python -m cplanner_jax.train --config configs/diffusion_planner.py \
        --workdir runs/diffusion_planner

Identical data, steps and schedule to `consistency_planner.py`; only the
parametrisation and the loss differ (`generative.edm_loss`). Closed-loop
validation samples it with DPM-Solver++(2M) in `policy.steps` = 10 steps.
"""

from cplanner_jax.configs import training


def get_config():
  return training.get_config('diffusion', 'paper')
