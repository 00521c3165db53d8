"""The diffusion baseline: the same DiT network under EDM, DPM-Solver-10.

    python -m cplanner_jax.train --config configs/diffusion_planner.py --workdir runs/diffusion_planner

The defaults live in the package, `cplanner_jax/configs/diffusion_planner.py` (its
docstring has the details), so that an installed package has them too; this
file re-exports them for the command line.
"""

from cplanner_jax.configs.diffusion_planner import get_config

__all__ = ['get_config']
