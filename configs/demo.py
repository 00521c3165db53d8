"""The CPU demo: a small ConsistencyPlanner trained on the generated suite.

    python -m cplanner_jax.train --config configs/demo.py --workdir runs/demo

The defaults live in the package, `cplanner_jax/configs/demo.py` (its
docstring has the details), so that an installed package has them too; this
file re-exports them for the command line.
"""

from cplanner_jax.configs.demo import get_config

__all__ = ['get_config']
