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

import contextlib
import json
import logging
import pathlib
import re
from typing import Any

import ml_collections
import orbax.checkpoint as ocp

from cplanner_jax import generative
from cplanner_jax import tokenize
from cplanner_jax.models import make_planner

CONFIG_FILE = 'config.json'
CHECKPOINTS = 'checkpoints'
BEST = 'best'


class CheckpointRestoreError(RuntimeError):
  """A checkpoint step on disk could not be read back (a damaged or
  partial file, or another model's); the message names the step directory,
  the damaged file where it finds one, and what to do."""


class _DropReadOnlyNotice(logging.Filter):
  """Orbax logs 'Given directory is read only' at WARNING for every
  read-only manager: the read-only mode is this module's choice for
  loading, nothing a user can act on."""

  def filter(self, record: logging.LogRecord) -> bool:
    return not record.getMessage().startswith('Given directory is read only')


@contextlib.contextmanager
def _without_read_only_notice():
  absl_logger = logging.getLogger('absl')
  notice = _DropReadOnlyNotice()
  absl_logger.addFilter(notice)
  try:
    yield
  finally:
    absl_logger.removeFilter(notice)


def manager(directory: pathlib.Path, *, max_to_keep: int | None,
            best_metric: str | None = None, best_mode: str = 'min',
            items: tuple[str, ...] = ('state', 'loader', 'ema'),
            read_only: bool = False) -> ocp.CheckpointManager:
  """A synchronous CheckpointManager (saves complete before training goes
  on, so a checkpoint on disk is always whole); `read_only` for loading
  (it keeps every step and saves none)."""
  best_fn = None
  if best_metric is not None:
    best_fn = lambda metrics: float(metrics[best_metric])
  # Read-only managers get the options Orbax would force on them anyway
  # (keep all, save never), so that it does not warn that it changed them.
  options = ocp.CheckpointManagerOptions(
      max_to_keep=None if read_only else max_to_keep,
      save_interval_steps=0 if read_only else 1,
      create=not read_only, read_only=read_only,
      best_fn=best_fn, best_mode=best_mode,
      enable_async_checkpointing=False)
  with _without_read_only_notice():
    return ocp.CheckpointManager(directory.absolute(), item_names=items,
                                 options=options)


def restore(mngr: ocp.CheckpointManager, step: int, args, remedy: str):
  """`mngr.restore(step, args)`, a failure to read the files raised as a
  CheckpointRestoreError naming the step directory, the damaged file where
  Orbax's message names one, the steps on disk and `remedy` (what the
  caller's user can do instead).
  """
  try:
    return mngr.restore(step, args=args)
  except Exception as error:  # pylint: disable=broad-except
    # Orbax and TensorStore raise ValueError, OSError, KeyError, ... for a
    # damaged or mismatched step depending on which file and how: to a user
    # all mean this step cannot be used.
    step_dir = pathlib.Path(mngr.directory) / str(step)
    damaged = _damaged_file(step_dir, error)
    cause = (f'the file {damaged} is damaged or incomplete' if damaged else
             'a file under it is damaged, or it holds another model than '
             'the config describes')
    raise CheckpointRestoreError(
        f'checkpoint {step_dir} cannot be restored: {cause} '
        f'({type(error).__name__}: {_first_line(error)}). Steps on disk in '
        f'{step_dir.parent}: {sorted(mngr.all_steps())}. {remedy}'
    ) from error


def _damaged_file(step_dir: pathlib.Path, error: Exception
                  ) -> pathlib.Path | None:
  """The file of `step_dir` a restore failed on: the one TensorStore's
  message quotes, else the first of Orbax's JSON files that does not parse
  (a Python error from reading one names no file)."""
  for quoted in re.findall(r'"([^"]+)"', str(error)):
    path = pathlib.Path(quoted)
    if path.is_file() and path.is_relative_to(step_dir):
      return path
  for path in sorted(step_dir.rglob('*')):
    if (not path.is_file() or path.name == 'commit_success.txt' or
        path.suffix == '.ocdbt' or path.parent.name == 'd'):
      continue  # not JSON: TensorStore's data and Orbax's commit markers
    try:
      json.loads(path.read_bytes().decode('utf-8'))
    except (UnicodeDecodeError, ValueError):
      return path
  return None


def _first_line(error: Exception) -> str:
  text = str(error).strip()
  return text.splitlines()[0][:300] if text else repr(error)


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
    CheckpointRestoreError: the chosen step does not read back (naming it,
      the file and `field`).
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
  restored = restore(mngr, step, ocp.args.Composite(
      ema=ocp.args.StandardRestore()),
                     _load_remedy(workdir, directory, mngr, step, field))
  return planner, restored['ema'], config


def _load_remedy(workdir: pathlib.Path, directory: pathlib.Path,
                 mngr: ocp.CheckpointManager, step: int, field: str) -> str:
  """What a user can do when `load_planner`'s step does not read back."""
  step_dir = directory.absolute() / str(step)
  earlier = [s for s in mngr.all_steps() if s < step]
  others = (sorted(int(p.name) for p in (workdir / CHECKPOINTS).iterdir()
                   if p.name.isdigit())
            if directory.name == BEST and (workdir / CHECKPOINTS).is_dir()
            else [])
  if earlier:
    instead = f'step {max(earlier)} of {directory}'
  elif others:
    instead = f'step {max(others)} of {workdir / CHECKPOINTS}'
  else:
    instead = None
  if instead is None:
    return (f'{field}={str(workdir)!r} has no other step: restore the '
            'workdir from a copy (the committed ones: `git checkout -- '
            'checkpoints/`) or retrain it.')
  return (f'Move {step_dir} out of {directory} and {field}='
          f'{str(workdir)!r} loads {instead}; or restore the workdir from a '
          'copy (the committed ones: `git checkout -- checkpoints/`), or '
          'retrain it.')


def as_dict(tree: Any) -> Any:
  """Flax params as plain nested dicts (what a restore without a target
  gives back), so saved and restored trees compare leaf for leaf."""
  if isinstance(tree, dict) or hasattr(tree, 'items'):
    return {k: as_dict(v) for k, v in tree.items()}
  return tree
