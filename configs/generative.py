"""Consistency, EDM and DPM-Solver settings (`docs/CONSISTENCY.md`).

    .venv/bin/python benchmarks/consistency_toy.py
    .venv/bin/python -m pytest tests/generative -q

The numbers are the field defaults of `cplanner_jax.generative`'s frozen
dataclasses (their one owner); the package's
`cplanner_jax/configs/generative.py` builds this ConfigDict from them and
this file re-exports it. `cplanner_jax.generative.from_config(get_config())`
is the default `GenerativeConfig`.
"""

from cplanner_jax.configs.generative import get_config

__all__ = ['get_config']
