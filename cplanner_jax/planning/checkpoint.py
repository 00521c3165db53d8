"""Training workdirs on disk, and loading a trained planner from one.

The trainer writes workdirs (`cplanner_jax.train`); the evaluator and the
trainer's distillation teacher read them back here.

    workdir/
      config.json            the training config (rebuilds the planner)
      checkpoints/<step>/    the last `keep_checkpoints`: items 'state'
                             (everything a resumed run needs), 'loader'
                             (grain's position) and 'ema' (the weights)
      best/<step>/           'ema' and 'metrics' of the best validation
      metrics.jsonl          one row per logged step and validation
      tensorboard/           event files

Orbax writes each step to a temporary directory and renames it when
complete, so a run killed mid-save leaves the previous checkpoints intact.

    planner, params, config = load_planner('runs/demo')   # best, else last
"""

from __future__ import annotations

import json
import pathlib
from typing import Any

import ml_collections
import orbax.checkpoint as ocp

from cplanner_jax import generative
from cplanner_jax import tokenize
from cplanner_jax.models import make_planner

CONFIG_FILE = 'config.json'
CHECKPOINTS = 'checkpoints'
BEST = 'best'


def manager(directory: pathlib.Path, *, max_to_keep: int,
            best_metric: str | None = None, best_mode: str = 'min',
            items: tuple[str, ...] = ('state', 'loader', 'ema'),
            read_only: bool = False) -> ocp.CheckpointManager:
  """A synchronous CheckpointManager (saves complete before training goes
  on, so a checkpoint on disk is always whole)."""
  best_fn = None
  if best_metric is not None:
    best_fn = lambda metrics: float(metrics[best_metric])
  options = ocp.CheckpointManagerOptions(
      max_to_keep=max_to_keep, create=not read_only, read_only=read_only,
      best_fn=best_fn, best_mode=best_mode,
      enable_async_checkpointing=False)
  return ocp.CheckpointManager(directory.absolute(), item_names=items,
                               options=options)


def generative_config(config: ml_collections.ConfigDict
                      ) -> generative.GenerativeConfig:
  """A training config's generative settings, iCT's total steps taken from
  the run length (only the trainer knows it)."""
  gen = config.generative
  if gen.loss == 'ict' and gen.ict.total_steps is None:
    gen = ml_collections.ConfigDict(gen.to_dict())
    gen.ict.total_steps = int(config.num_train_steps)
  return generative.from_config(gen)


def save_config(workdir: pathlib.Path, config: ml_collections.ConfigDict):
  workdir.mkdir(parents=True, exist_ok=True)
  tmp = workdir / (CONFIG_FILE + '.tmp')
  tmp.write_text(config.to_json_best_effort(indent=2))
  tmp.replace(workdir / CONFIG_FILE)


def _checkpoint_root(path: pathlib.Path) -> tuple[pathlib.Path, pathlib.Path]:
  """(workdir holding config.json, checkpoint manager directory)."""
  for sub in (BEST, CHECKPOINTS):
    if (path / CONFIG_FILE).exists() and (path / sub).is_dir() and any(
        (path / sub).iterdir()):
      return path, path / sub
  raise FileNotFoundError(
      f'{path}: not a training workdir with a checkpoint (expected '
      f'{CONFIG_FILE} and a non-empty {BEST}/ or {CHECKPOINTS}/ inside)')


def load_planner(path: str | pathlib.Path, field: str = 'checkpoint'):
  """(planner, EMA params, training config) of a workdir's best checkpoint
  (else its latest).

  Args:
    path: a training workdir (or a copy of one: `config.json` plus
      `best/` or `checkpoints/`).
    field: the config field that named `path`, for error messages.

  Raises:
    FileNotFoundError: naming `path` and `field`.
  """
  path = pathlib.Path(path)
  try:
    workdir, directory = _checkpoint_root(path)
  except FileNotFoundError as error:
    raise FileNotFoundError(f'{field}={str(path)!r}: {error}') from None
  config = ml_collections.ConfigDict(
      json.loads((workdir / CONFIG_FILE).read_text()))
  tokenizer = tokenize.TokenizerConfig.from_config(config.tokenizer)
  planner = make_planner(config.planner, tokenizer)
  mngr = manager(directory, max_to_keep=1, items=('ema',), read_only=True)
  step = mngr.latest_step()
  restored = mngr.restore(step, args=ocp.args.Composite(
      ema=ocp.args.StandardRestore()))
  return planner, restored['ema'], config


def as_dict(tree: Any) -> Any:
  """Flax params as plain nested dicts (what a restore without a target
  gives back), so saved and restored trees compare leaf for leaf."""
  if isinstance(tree, dict) or hasattr(tree, 'items'):
    return {k: as_dict(v) for k, v in tree.items()}
  return tree
