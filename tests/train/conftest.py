"""Fixtures of the training tests: one small generated split per session,
and a persistent compilation cache shared with the trainer subprocesses (a
restarted run recompiles nothing, so kill-and-resume tests stay short)."""

import os

import jax
import pytest

from cplanner_jax.scenarios import generate
from tests.train import train_testlib


@pytest.fixture(scope='session')
def compile_cache(tmp_path_factory):
  path = tmp_path_factory.mktemp('jax_cache')
  jax.config.update('jax_compilation_cache_dir', str(path))
  jax.config.update('jax_persistent_cache_min_compile_time_secs', 0.0)
  return path


@pytest.fixture(scope='session')
def train_split(tmp_path_factory, compile_cache):
  """Reader spec of a generated training split of `NUM_SCENARIOS`."""
  del compile_cache
  out = tmp_path_factory.mktemp('train_split')
  generate.write_split('train', train_testlib.NUM_SCENARIOS, 0, out,
                       workers=2)
  return f'{out}/train.tfrecord*'


@pytest.fixture
def train_config(train_split, tmp_path_factory):
  """A tiny consistency planner's config over `train_split`, its TFDS
  dataset in a session dir (built once, reused by every test)."""
  return train_testlib.tiny_config(
      train_split, str(tmp_path_factory.getbasetemp() / 'tfds'))


@pytest.fixture
def subprocess_env(compile_cache):
  env = dict(os.environ)
  env['JAX_COMPILATION_CACHE_DIR'] = str(compile_cache)
  env['JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS'] = '0'
  env['JAX_PLATFORMS'] = 'cpu'
  return env
