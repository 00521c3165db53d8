"""Shared fixtures. The real WOMD records are read, never copied."""

import os
import pathlib

import pytest

from tests import xla_helpers

# Before any test module imports jax (see tests/xla_helpers.py).
xla_helpers.compile_fast()

WOMD_DIR = pathlib.Path(__file__).resolve().parents[1].parent / 'shared' / 'data' / 'womd'
WOMD_EXAMPLE = WOMD_DIR / 'motion_data_one_example.tfrecord'
WOMD_SCENARIOS = (WOMD_DIR / 'motion_data_one_scenario.tfrecord',
                  WOMD_DIR / 'womd_scenario_input.tfrecord')


def _require(path: pathlib.Path) -> pathlib.Path:
  if not path.exists():
    pytest.skip(f'real WOMD record {path} is absent (only present beside the '
                'developers\' checkout; see README)')
  return path


@pytest.fixture
def womd_example_path() -> pathlib.Path:
  """The real tf.Example record (scenario a3bb37c25ce56418)."""
  return _require(WOMD_EXAMPLE)


@pytest.fixture(params=[p.name for p in WOMD_SCENARIOS])
def womd_scenario_path(request) -> pathlib.Path:
  """Each of the two real Scenario-proto records."""
  return _require(WOMD_DIR / request.param)


@pytest.fixture(scope='session', autouse=True)
def compile_cache(tmp_path_factory):
  """One persistent compilation cache for the whole run (shared by xdist
  workers and by the trainer subprocesses): many tests build the same
  rollout or planner again, and a second build then loads the executable
  instead of compiling it."""
  import jax  # pylint: disable=g-import-not-at-top
  root = tmp_path_factory.getbasetemp()
  if os.environ.get('PYTEST_XDIST_WORKER'):
    root = root.parent  # every worker's basetemp sits in one run dir
  path = root / 'jax_cache'
  path.mkdir(exist_ok=True)
  jax.config.update('jax_compilation_cache_dir', str(path))
  jax.config.update('jax_persistent_cache_min_compile_time_secs', 0.0)
  return path


# The longest test files, started first: `make test` hands whole files to
# two xdist workers in collection order, and a long file picked up last
# would leave the other worker idle at the end.
_LONG_FIRST = ('scenarios/test_quality.py', 'train/test_resume.py',
               'train/test_learning.py', 'evaluation/test_evaluate_policies.py',
               'evaluation/test_evaluate.py', 'test_demo.py',
               'generative/test_consistency_toy.py')


def pytest_collection_modifyitems(config, items):
  del config

  def rank(item):
    path = item.nodeid.split('::')[0]
    for i, name in enumerate(_LONG_FIRST):
      if path.endswith(name):
        return i
    return len(_LONG_FIRST)

  items.sort(key=rank)  # stable: the order within a rank is kept
