"""The CPU budget of the reproduction table: each method in at most 25
minutes on 2 CPU cores.

    python -m cplanner_jax.train --config configs/cpu.py --workdir runs/cpu_consistency
    python -m cplanner_jax.train --config configs/cpu.py:mlp --workdir runs/cpu_mlp

The defaults live in the package, `cplanner_jax/configs/cpu.py` (its
docstring has the details), so that an installed package has them too; this
file re-exports them for the command line.
"""

from cplanner_jax.configs.cpu import get_config

__all__ = ['get_config']
