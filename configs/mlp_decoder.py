"""The paper's ablation: the same encoder and route feature, an MLP head.

    python -m cplanner_jax.train --config configs/mlp_decoder.py --workdir runs/mlp_decoder

The defaults live in the package, `cplanner_jax/configs/mlp_decoder.py` (its
docstring has the details), so that an installed package has them too; this
file re-exports them for the command line.
"""

from cplanner_jax.configs.mlp_decoder import get_config

__all__ = ['get_config']
