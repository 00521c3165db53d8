"""The paper's closed-loop table over 3 seeds (see the package's
`cplanner_jax/configs/reproduce.py` for the methods and their checkpoints).

    python -m cplanner_jax.evaluate --config configs/reproduce.py
"""

from cplanner_jax.configs.reproduce import get_config

__all__ = ['get_config']
