"""Scene tokenizer settings (PlanT / EasyChauffeur tokens, ConsistencyPlanner).

    python -m cplanner_jax.visualize.tokens RECORD \
        --out docs/tokens_real_scenario.png [--layout latentdriver]
    python benchmarks/tokenize_throughput.py

`get_config()` is the project's default layout; `get_config('latentdriver')`
reproduces the LatentDriver harness' layout (raw units, storage order;
`cplanner_jax/tokenize/layouts.py` lists every difference). The numbers and
their sources are written once, as the field defaults of
`cplanner_jax.tokenize.TokenizerConfig` (the frozen dataclass passed to
jitted code): this config is `TokenizerConfig.for_layout(layout)` as a
ConfigDict, and `TokenizerConfig.from_config` converts an edited one back.
"""

import ml_collections

from cplanner_jax import config_files
from cplanner_jax.tokenize.config import TokenizerConfig


def get_config(layout: str = 'default') -> ml_collections.ConfigDict:
  return config_files.config_dict_from(TokenizerConfig.for_layout(layout))
