"""Default definition of the embedded generated scenario suite.

Used by:
  python -m cplanner_jax.scenarios.generate --split train \
      --num-scenarios 20000 --seed 0 --out data_cache/suite/train \
      --shards 20 --workers 2 [--config configs/suite.py]

The definition lives in the package, `cplanner_jax/configs/suite.py` (the
generator's default, so that an installed package has it too); this file
re-exports it. A variant imports `get_config` from there and edits the
result.
"""

from cplanner_jax.configs.suite import get_config

__all__ = ['get_config']
