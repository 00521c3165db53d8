"""Scene tokenizer settings (PlanT / EasyChauffeur tokens, ConsistencyPlanner).

    python -m cplanner_jax.visualize.tokens RECORD \
        --out docs/tokens_real_scenario.png [--layout latentdriver]
    python benchmarks/tokenize_throughput.py

The numbers are the field defaults of `cplanner_jax.tokenize.TokenizerConfig`
(their one owner); the package's `cplanner_jax/configs/tokenizer.py` builds
this ConfigDict from it and this file re-exports it: `get_config()` is the
default layout, `get_config('latentdriver')` the LatentDriver harness'
layout.
"""

from cplanner_jax.configs.tokenizer import get_config

__all__ = ['get_config']
