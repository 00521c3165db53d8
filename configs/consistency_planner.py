"""ConsistencyPlanner at the paper's size and schedule (docs/PAPER.md).

    python -m cplanner_jax.train --config configs/consistency_planner.py --workdir runs/consistency_planner

The defaults live in the package, `cplanner_jax/configs/consistency_planner.py` (its
docstring has the details), so that an installed package has them too; this
file re-exports them for the command line.
"""

from cplanner_jax.configs.consistency_planner import get_config

__all__ = ['get_config']
