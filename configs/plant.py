"""The PlanT-style baseline: regression from the CLS feature (GRU head).

    python -m cplanner_jax.train --config configs/plant.py --workdir runs/plant

The defaults live in the package, `cplanner_jax/configs/plant.py` (its
docstring has the details), so that an installed package has them too; this
file re-exports them for the command line.
"""

from cplanner_jax.configs.plant import get_config

__all__ = ['get_config']
