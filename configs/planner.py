"""Planner model sizes ('paper', 'small', 'tiny').

    python -m cplanner_jax.model_summary --size paper

The defaults live in the package, `cplanner_jax/configs/planner.py`, so that
an installed package has them too; this file re-exports them for the command
line. A variant imports `get_config` from there and edits the result.
"""

from cplanner_jax.configs.planner import get_config

__all__ = ['get_config']
