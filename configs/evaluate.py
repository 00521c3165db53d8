"""Closed-loop evaluation of an ego policy on WOMD records.

    python -m cplanner_jax.evaluate --config configs/evaluate.py \
        --config.data.path='out/demo/validation/validation.tfrecord*' \
        --config.policy.name=expert --config.sim.agents=idm

The defaults (the planning protocol of `docs/LATENTDRIVER.md`, owned by
`cplanner_jax.sim.config.PROTOCOL`) live in the package,
`cplanner_jax/configs/evaluate.py`, so that an installed package has them
too; this file re-exports them for the command line. A variant
imports `get_config` from there and edits the result.
"""

from cplanner_jax.configs.evaluate import get_config

__all__ = ['get_config']
