"""Fixtures of the training tests: one small generated split per session;
the trainer subprocesses share the run's persistent compilation cache
(`tests/conftest.py`), so a restarted run recompiles nothing."""

import pytest

from cplanner_jax.scenarios import generate
from tests.train import train_helpers


@pytest.fixture(scope='session')
def train_split(tmp_path_factory, compile_cache):
  """Reader spec of a generated training split of `NUM_SCENARIOS`."""
  del compile_cache
  out = tmp_path_factory.mktemp('train_split')
  generate.write_split('train', train_helpers.NUM_SCENARIOS, 0, out,
                       workers=2)
  return f'{out}/train.tfrecord*'


@pytest.fixture
def train_config(train_split, tmp_path_factory):
  """A tiny consistency planner's config over `train_split`, its TFDS
  dataset in a session dir (built once, reused by every test)."""
  return train_helpers.tiny_config(
      train_split, str(tmp_path_factory.getbasetemp() / 'tfds'))


@pytest.fixture
def subprocess_env(compile_cache):
  return train_helpers.subprocess_env(compile_cache)
