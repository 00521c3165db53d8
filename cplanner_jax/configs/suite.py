"""Default definition of the embedded generated scenario suite.

Used by:
  python -m cplanner_jax.scenarios.generate --split train \
      --num-scenarios 20000 --seed 0 --out data_cache/suite/train --shards 20 --workers 2
(this module is the default `--config`; `configs/suite.py` re-exports it).
The dataset itself is generated on demand and never committed; this file is
what is tracked.
"""

import ml_collections

from cplanner_jax.data import datatypes


def get_config() -> ml_collections.ConfigDict:
  config = ml_collections.ConfigDict()
  # Bump when generated data changes for the same arguments.
  config.version = '2.2.0'
  # Family mix (relative weights, keyed by family name). The defaults are
  # the registered weights (`cplanner_jax/scenarios/families/registry.py`,
  # their one owner); a variant edits entries here, and a weight of 0 leaves
  # a family out. Imported here, not at the top, so that importing the
  # configs does not import the scenario builders.
  from cplanner_jax.scenarios import families  # pylint: disable=g-import-not-at-top
  config.family_weights = ml_collections.ConfigDict(
      families.default_weights())
  # Default split sizes (scenarios) for `make`-style full generation.
  config.split_sizes = ml_collections.ConfigDict({
      'train': 20_000, 'validation': 2_000, 'test': 2_000})
  # Resampling budget per scenario before giving up (an error).
  config.max_attempts = 25
  # Scenes with fewer objects (valid in any frame) are resampled: WOMD
  # scenes carry 20-128 (docs/SCENARIOS.md).
  config.min_num_objects = 20
  # Validation thresholds (the bicycle envelope of docs/WAYMAX.md's dynamics).
  config.max_abs_accel = 6.0
  config.max_abs_curvature = 0.3
  # Padding: identical to real WOMD, owned by the data layer.
  padding = datatypes.PaddingConfig()
  config.max_num_objects = padding.max_num_objects
  config.max_num_roadgraph_points = padding.max_num_roadgraph_points
  config.num_traffic_lights = padding.num_traffic_lights
  # Scenarios per output shard when --shards is not given.
  config.scenarios_per_shard = 1000
  return config
