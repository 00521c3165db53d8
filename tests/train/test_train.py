"""The trainer: learning, NaN stop, exact resume, devices and processes."""

import json
import os
import pathlib
import signal
import socket
import subprocess
import time

import jax
import numpy as np
import pytest

from cplanner_jax import evaluate as evaluate_lib
from cplanner_jax.configs import evaluate as evaluate_config
from cplanner_jax.models import planner as planner_lib
from cplanner_jax.planning import checkpoint as checkpoints
from cplanner_jax.train import loader as loader_lib
from cplanner_jax.train import losses
from cplanner_jax.train import samples as samples_lib
from cplanner_jax.train import trainer
from tests.train import train_testlib


@pytest.mark.slow
@pytest.mark.parametrize('kind', planner_lib.KINDS)
def test_a_few_steps_lower_the_loss(kind, train_config, tmp_path):
  train_config.planner.kind = kind
  run = trainer.Trainer(train_config, tmp_path)
  builder = trainer.prepare_dataset(train_config)
  batch = run.global_batch(next(loader_lib.make_loader(
      builder, 'train', batch_size=train_config.batch_size, seed=0)))
  # The same samples, noise and times before and after (one compile: the
  # samples are drawn inside): only the parameters change between the two.
  evaluate = jax.jit(lambda params, batch: losses.planner_loss(
      run.planner, run.generative, params,
      samples_lib.make_samples(batch, jax.random.PRNGKey(0), run.samples),
      jax.random.PRNGKey(1), step=0, deterministic=True)[0])
  state = run.init_state()
  before = float(evaluate(state.params, batch))
  for _ in range(25):
    state, metrics = run.step_fn(state, batch, None)
  after = float(evaluate(state.params, batch))
  assert np.isfinite(before) and np.isfinite(after)
  # Fixed samples, noise and times: a drop is the parameters' doing. EDM's
  # weighted loss keeps a large part it cannot lower (8.5 % drop measured
  # for diffusion after 25 steps), so the bar is 5 %.
  assert after < 0.95 * before, (kind, before, after)


def test_a_nan_loss_stops_the_run_naming_the_step(train_config, tmp_path):
  # A NaN learning rate turns the parameters NaN at step 1, so the loss of
  # step 2 is NaN.
  train_config.optimizer.learning_rate = float('nan')
  with pytest.raises(trainer.TrainingDivergedError,
                     match=r'loss is nan at step 2'):
    trainer.train(train_config, tmp_path)
  # The checkpoints on disk hold no NaN step.
  assert not (tmp_path / 'checkpoints' / '2').exists()


# One uninterrupted single-device run serves as the reference of both the
# kill-and-resume and the four-device tests. Few steps: Adam's normalised
# step lets a near-zero gradient's last-bit change (another reduction
# order) grow by up to lr a step; over 12 steps one bias measured 36 % of
# lr x steps apart, over 4 steps every parameter stayed within 0.4 %.
REFERENCE_STEPS = 4


def _reference_config(config):
  config.num_train_steps = REFERENCE_STEPS
  config.checkpoint_every = 1
  config.validation.num_scenarios = 0  # one compile less per run
  return config


@pytest.fixture(scope='module')
def reference_run(train_split, tmp_path_factory, compile_cache):
  """(params, result) of `_reference_config`, run in a subprocess."""
  config = _reference_config(train_testlib.tiny_config(
      train_split, str(tmp_path_factory.getbasetemp() / 'tfds')))
  env = train_testlib.subprocess_env(compile_cache)
  return train_testlib.run(config, tmp_path_factory.mktemp('reference'), env)


@pytest.mark.slow
def test_kill_and_resume_is_bit_identical(train_config, tmp_path,
                                          subprocess_env, reference_run):
  train_config = _reference_config(train_config)
  whole, whole_result = reference_run
  workdir = tmp_path / 'killed'
  process = subprocess.Popen(train_testlib.run_command(train_config, workdir),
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
  resumed, resumed_result = train_testlib.run(train_config, workdir,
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
  four, four_result = train_testlib.run(train_config, tmp_path / 'four', env)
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


def _free_port() -> int:
  with socket.socket() as s:
    s.bind(('127.0.0.1', 0))
    return s.getsockname()[1]


def _run_two_processes(config, workdir, env):
  port = _free_port()
  processes = []
  for index in range(2):
    process_env = dict(env)
    process_env.update(CPLANNER_COORDINATOR=f'127.0.0.1:{port}',
                       CPLANNER_NUM_PROCESSES='2',
                       CPLANNER_PROCESS_ID=str(index))
    processes.append(subprocess.Popen(
        train_testlib.run_command(config, workdir), env=process_env,
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
  outputs = [p.communicate(timeout=600)[0] for p in processes]
  for process, output in zip(processes, outputs):
    assert process.returncode == 0, output[-4000:]
  return outputs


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


@pytest.fixture(scope='module')
def trained_workdir(train_split, tmp_path_factory):
  """A workdir of the tiny default config, trained in this process."""
  config = train_testlib.tiny_config(
      train_split, str(tmp_path_factory.getbasetemp() / 'tfds'))
  workdir = tmp_path_factory.mktemp('trained')
  trainer.train(config, workdir)
  return workdir


def test_a_trained_workdir_loads_as_a_planner(train_config, trained_workdir):
  planner, params, config = checkpoints.load_planner(trained_workdir)
  assert planner.kind == 'consistency'
  assert config.num_train_steps == train_config.num_train_steps
  assert jax.tree.structure(params) == jax.tree.structure(
      checkpoints.as_dict(trainer.Trainer(train_config, trained_workdir)
                          .init_state().params))
  with pytest.raises(FileNotFoundError, match='policy.checkpoint'):
    checkpoints.load_planner(trained_workdir / 'missing',
                             'policy.checkpoint')


def test_the_evaluator_runs_a_trained_workdir(train_config, trained_workdir,
                                              tmp_path):
  workdir = trained_workdir
  config = evaluate_config.get_config()
  config.data.path = train_config.data.train_path
  config.data.max_scenarios = 2
  config.batch_size = 2
  config.progress_bar = False
  config.output_dir = str(tmp_path / 'eval')
  config.policy.name = 'consistency'
  config.policy.checkpoint = str(workdir)
  summary = evaluate_lib.evaluate(config)
  assert summary['num_scenarios'] == 2
  assert all(np.isfinite(summary['all'][k]) for k in ('OR', 'CR', 'PR'))
  config.policy.name = 'mlp_decoder'
  with pytest.raises(evaluate_lib.CheckpointError,
                     match=r"policy.checkpoint=.*'consistency' planner"):
    evaluate_lib.evaluate(config)
  config.policy.checkpoint = str(tmp_path / 'nothing')
  with pytest.raises(FileNotFoundError,
                     match=r"config.policy.checkpoint='.*nothing'"):
    evaluate_lib.evaluate(config)
