"""Training: the TFDS dataset, in-graph samples, losses and the trainer.

    python -m cplanner_jax.train --config configs/demo.py --workdir runs/demo

Data flows `dataset` (TFDS builder over reader paths) -> `loader` (grain)
-> `samples` (frames tokenized inside the jitted step) -> `losses` ->
`trainer` (optimiser, EMA, checkpoints, closed-loop validation).

`train`, `TrainingDivergedError` and `load_planner` are read from their
modules when first used: the training configs import `first_run` and
`samples` from this package, and an eager import of the trainer here would
load TFDS, grain and orbax with every config.
"""

import importlib

# Name -> the module that defines it.
_LAZY = {
    'TrainingDivergedError': 'cplanner_jax.train.trainer',
    'load_planner': 'cplanner_jax.planning.checkpoint',
    'train': 'cplanner_jax.train.trainer',
}

__all__ = sorted(_LAZY)


def __getattr__(name: str):
  if name in _LAZY:
    return getattr(importlib.import_module(_LAZY[name]), name)
  raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
