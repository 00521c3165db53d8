"""Exact resume after a kill, 4 devices against 1, and 2 processes."""

import json
import signal
import subprocess
import time

import numpy as np
import pytest

from tests import distributed_helpers
from tests.train import train_helpers


# One uninterrupted single-device run serves as the reference of both the
# kill-and-resume and the four-device tests. Few steps, and a larger Adam
# eps: Adam's normalised step turns a near-zero gradient whose sign flips
# with the reduction order (4 devices sum in another order) into +-lr a
# step. With eps 1e-8, one route-encoder bias ended 18 % of lr x steps
# apart over 4 steps (suite 2.0 data); eps 1e-5 damps only gradients far
# below the ones that train.
REFERENCE_STEPS = 4
ADAM_EPS = 1e-5


def _reference_config(config):
  config.num_train_steps = REFERENCE_STEPS
  config.optimizer.eps = ADAM_EPS
  config.checkpoint_every = 1
  config.validation.num_scenarios = 0  # one compile less per run
  return config


@pytest.fixture(scope='module')
def reference_run(train_split, tmp_path_factory, compile_cache):
  """(params, result) of `_reference_config`, run in a subprocess."""
  config = _reference_config(train_helpers.tiny_config(
      train_split, str(tmp_path_factory.getbasetemp() / 'tfds')))
  env = train_helpers.subprocess_env(compile_cache)
  return train_helpers.run(config, tmp_path_factory.mktemp('reference'), env)


@pytest.mark.slow
def test_kill_and_resume_is_bit_identical(train_config, tmp_path,
                                          subprocess_env, reference_run):
  train_config = _reference_config(train_config)
  whole, whole_result = reference_run
  workdir = tmp_path / 'killed'
  process = subprocess.Popen(train_helpers.run_command(train_config, workdir),
                             env=subprocess_env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
  first = workdir / 'checkpoints' / '1' / 'commit_success.txt'
  deadline = time.monotonic() + 300
  while not first.exists() and time.monotonic() < deadline:
    assert process.poll() is None, 'the run ended before its first checkpoint'
    time.sleep(0.005)
  process.send_signal(signal.SIGKILL)
  process.wait()
  kept = sorted(int(p.name) for p in (workdir / 'checkpoints').iterdir()
                if p.name.isdigit())
  assert kept and kept[-1] < REFERENCE_STEPS, kept  # killed mid-run
  resumed, resumed_result = train_helpers.run(train_config, workdir,
                                              subprocess_env)
  assert resumed_result['loss'] == whole_result['loss']
  assert resumed.keys() == whole.keys()
  for name in whole:
    np.testing.assert_array_equal(resumed[name], whole[name], err_msg=name)


@pytest.mark.slow
def test_four_devices_give_the_loss_and_params_of_one(train_config, tmp_path,
                                                      subprocess_env,
                                                      reference_run):
  train_config = _reference_config(train_config)
  env = dict(subprocess_env)
  env['XLA_FLAGS'] = (env.get('XLA_FLAGS', '') +
                      ' --xla_force_host_platform_device_count=4')
  one, one_result = reference_run
  four, four_result = train_helpers.run(train_config, tmp_path / 'four', env)
  assert (one_result['devices'], four_result['devices']) == (1, 4)
  np.testing.assert_allclose(four_result['loss'], one_result['loss'],
                             rtol=1e-4)
  # Float tolerance: another reduction order changes gradients in their
  # last bits, and Adam's normalised step turns a near-zero gradient's
  # change into a few % of the learning rate; 2 % of lr per step is allowed.
  tolerance = 0.02 * train_config.optimizer.learning_rate * (
      train_config.num_train_steps)
  for name in one:
    np.testing.assert_allclose(four[name], one[name], rtol=0,
                               atol=tolerance, err_msg=name)


def _run_two_processes(config, workdir, env):
  return distributed_helpers.run_processes(
      train_helpers.run_command(config, workdir), 2, env)


@pytest.mark.slow
def test_two_processes_train_checkpoint_and_resume(train_config, tmp_path,
                                                   subprocess_env):
  workdir = tmp_path / 'two'
  train_config.num_train_steps = 2
  train_config.validation.num_scenarios = 0
  _run_two_processes(train_config, workdir, subprocess_env)
  assert (workdir / 'checkpoints' / '2' / 'commit_success.txt').exists()
  result = json.loads((workdir / 'result.json').read_text())
  assert result['devices'] == 2 and np.isfinite(result['loss'])
  train_config.num_train_steps = 4
  outputs = _run_two_processes(train_config, workdir, subprocess_env)
  assert 'resumed' in outputs[0] and 'at step 2' in outputs[0]
  assert (workdir / 'checkpoints' / '4' / 'commit_success.txt').exists()
  rows = [json.loads(l) for l in
          (workdir / 'metrics.jsonl').read_text().splitlines()]
  assert [r['step'] for r in rows if r['kind'] == 'train'] == [1, 2, 3, 4]
