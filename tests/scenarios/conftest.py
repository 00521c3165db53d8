"""Fixtures of the scenario-suite tests: one generated suite per session."""

import os

import pytest

from cplanner_jax.data import reader
from cplanner_jax.scenarios import generate
from tests import xla_helpers

# The quality tests' suite size. At 1,000 (what the suite's issue asked for)
# generating it took 1,135 s of a 2,431 s `make test` on the 2-core machine,
# and CI ran past its 25 minutes; 500 halves that. The 1,000-scenario check
# is `CPLANNER_SUITE_TEST_N=1000` (it passed at 1,000 on 14f8357, docs/
# development.md); a smaller value makes a quick local run.
SUITE_SIZE = int(os.environ.get('CPLANNER_SUITE_TEST_N', '500'))


@pytest.fixture(scope='session')
def suite_config():
  return generate.load_config()


@pytest.fixture(scope='session')
def generated_suite(tmp_path_factory, suite_config):
  """`(manifest, spec)` of a validation split written by the real pipeline
  (2 workers, 4 shards) into a session tmp dir."""
  out = tmp_path_factory.mktemp('suite')
  with xla_helpers.optimised():
    manifest = generate.write_split('validation', SUITE_SIZE, 0, out,
                                    shards=4, workers=2, config=suite_config)
  return manifest, f'{out}/validation.tfrecord@4'


@pytest.fixture(scope='session')
def generated_scenarios(generated_suite):
  """The suite read back through the project's reader."""
  return list(reader.read_scenarios(generated_suite[1]))
