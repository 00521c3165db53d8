"""A fresh clone trains: the embedded suite's default splits are generated
on first use, and any other path that matches no file stops with the
command that generates a split for it (`ensure_data`, called by
`trainer.train` before it builds the dataset)."""

from __future__ import annotations

import pathlib

import jax
import ml_collections
from jax.experimental import multihost_utils

from cplanner_jax.data import reader
from cplanner_jax.scenarios import generate as generate_lib

# Where the embedded suite's splits live by default: the training configs
# (`configs/training.py: suite_split_path`) read them there, and
# `ensure_data` generates them there on first use.
SUITE_DIR = 'data_cache/suite'


def ensure_data(config: ml_collections.ConfigDict) -> None:
  """Makes a fresh clone train: a `data.train_path` or `validation.path`
  inside the embedded suite's directory (`configs.training.suite_split_path`)
  that matches no file is generated there first (process 0; the others
  wait), `data.suite` giving its size and seed.

  Raises:
    FileNotFoundError: another path that matches no file, naming its config
      field and the command that generates a split for it.
  """
  suite = config.data.suite
  fields = [('config.data.train_path', 'train', config.data.train_path,
             'train_scenarios', 'seed')]
  if config.validation.num_scenarios:
    fields.append(('config.validation.path', 'validation',
                   config.validation.path, 'validation_scenarios',
                   'validation_seed'))
  missing = []
  for field, split, path, size_field, seed_field in fields:
    num_scenarios, seed = int(suite[size_field]), int(suite[seed_field])
    try:
      reader.expand_spec(path)
      continue
    except FileNotFoundError as error:
      out = _suite_split_dir(path, split)
      if out is None:
        raise FileNotFoundError(
            f'{field}={path!r}: {error}. Generate a {split} split of the '
            'embedded suite with\n  ' + _generate_command(
                split, path, num_scenarios, seed) +
            f'\nor point {field} at existing records (a file, glob or '
            'path@N of generated or real WOMD shards).') from None
    missing.append((field, split, path, out, size_field, seed_field,
                    num_scenarios, seed))
  for (field, split, path, out, size_field, seed_field, num_scenarios,
       seed) in missing:
    if jax.process_index() == 0:
      print(f'train: {field}={path!r} (in the embedded suite\'s directory) '
            'matches no file: generating that split there '
            f'(config.data.suite.{size_field}={num_scenarios}, '
            f'config.data.suite.{seed_field}={seed})')
      generate_lib.ensure_split(split, num_scenarios, seed, out,
                                workers=int(suite.workers))
  if missing and jax.process_count() > 1:
    multihost_utils.sync_global_devices('cplanner_suite_generated')


def _suite_split_dir(path: str, split: str) -> pathlib.Path | None:
  """The directory `path` names if it reads generated `split` shards
  directly inside the suite's directory (SUITE_DIR/NAME/split.tfrecord*),
  else None."""
  path = pathlib.Path(path)
  suite_dir = pathlib.Path(SUITE_DIR).absolute()
  if (path.name == f'{split}.tfrecord*' and
      path.absolute().parent.parent == suite_dir):
    return path.parent
  return None


def _generate_command(split: str, path: str, num_scenarios: int,
                      seed: int) -> str:
  """`python -m cplanner_jax.scenarios.generate ...` writing shards that `path`
  matches when it names them as the generator does (DIR/split.tfrecord*),
  else into DIR for the user to point the field at."""
  directory = pathlib.Path(path).parent
  names_shards = pathlib.Path(path).name == f'{split}.tfrecord*'
  out = str(directory) if names_shards else 'DIR'
  command = (f'python -m cplanner_jax.scenarios.generate --split {split} '
             f'--num-scenarios {num_scenarios} --seed {seed} --out {out}')
  if not names_shards:
    command += f"  (then set it to 'DIR/{split}.tfrecord*')"
  return command
