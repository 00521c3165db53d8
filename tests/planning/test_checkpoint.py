"""Loading a checkpoint: a damaged one says which file and what to do; a
sound one loads without Orbax's or JAX's notices a user cannot act on; a
path that is no workdir names its field; the config beside it."""

import json
import logging
import pathlib
import shutil
import warnings

import jax
import numpy as np
import pytest

from cplanner_jax.planning import checkpoint

ROOT = pathlib.Path(__file__).resolve().parents[2]
DEMO = ROOT / 'checkpoints' / 'demo'
# The committed demo's one kept step (its best/ holds one).
STEP = next((DEMO / 'best').iterdir()).name


def _damaged_copy(tmp_path: pathlib.Path, relative: str) -> pathlib.Path:
  """A copy of the demo checkpoint with bytes 10..29 of one file
  overwritten; returns the workdir."""
  workdir = tmp_path / 'demo'
  shutil.copytree(DEMO, workdir)
  path = workdir / relative
  raw = bytearray(path.read_bytes())
  raw[10:30] = b'\xff' * 20
  path.write_bytes(bytes(raw))
  return workdir


def test_a_damaged_checkpoint_names_the_step_the_file_and_what_to_do(
    tmp_path):
  workdir = _damaged_copy(tmp_path, f'best/{STEP}/ema/_sharding')
  with pytest.raises(checkpoint.CheckpointRestoreError) as error:
    checkpoint.load_planner(workdir, 'config.policy.checkpoint')
  message = str(error.value)
  step_dir = workdir / 'best' / STEP
  assert message.startswith(f'checkpoint {step_dir} cannot be restored: '
                            f'the file {step_dir}/ema/_sharding is damaged')
  assert f'Steps on disk in {workdir}/best: [{STEP}]' in message
  assert (f"config.policy.checkpoint='{workdir}' has no other step: restore "
          'the workdir from a copy') in message
  assert 'retrain it' in message
  # Orbax's own error stays attached for a developer.
  assert 'Invalid JSON' in str(error.value.__cause__)


def test_a_damaged_best_step_points_at_the_last_checkpoint(tmp_path):
  workdir = _damaged_copy(tmp_path, f'best/{STEP}/ema/_sharding')
  shutil.copytree(workdir / 'best' / STEP, workdir / 'checkpoints' / '750')
  with pytest.raises(checkpoint.CheckpointRestoreError,
                     match=rf"Move .*best/{STEP} out of .*best and "
                           r"checkpoint='.*' loads step 750 of "
                           r'.*checkpoints'):
    checkpoint.load_planner(workdir)


def test_loading_a_checkpoint_logs_and_warns_nothing(caplog):
  jax.numpy.zeros(1).block_until_ready()  # JAX's fork warning armed
  with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter('always')
    with caplog.at_level(logging.INFO, logger='absl'):
      _, params, _ = checkpoint.load_planner(DEMO)
  assert jax.tree.leaves(params)
  notices = [r.getMessage() for r in caplog.records
             if r.levelno >= logging.WARNING]
  assert not notices, notices
  assert not [str(w.message) for w in caught], caught
  # The filter is scoped to the loader: Orbax's logger is left as it was.
  assert not logging.getLogger('absl').filters


def test_a_path_that_is_no_workdir_names_the_field_and_what_it_expects(
    tmp_path):
  with pytest.raises(FileNotFoundError) as error:
    checkpoint.load_planner(tmp_path / 'nothing', 'config.policy.checkpoint')
  assert str(error.value) == (
      f"config.policy.checkpoint='{tmp_path}/nothing': {tmp_path}/nothing: "
      'not a training workdir with a checkpoint (expected config.json and a '
      'non-empty best/ or checkpoints/ inside)')
  # config.json alone, or with empty step folders, is no checkpoint either.
  shutil.copy(DEMO / 'config.json', tmp_path / 'config.json')
  (tmp_path / 'best').mkdir()
  (tmp_path / 'checkpoints').mkdir()
  with pytest.raises(FileNotFoundError, match=r"^checkpoint='.*': .*not a "
                                              'training workdir'):
    checkpoint.load_planner(tmp_path)


def test_without_a_best_step_the_last_checkpoint_loads(tmp_path):
  workdir = tmp_path / 'demo'
  shutil.copytree(DEMO, workdir)
  (workdir / 'best').rename(workdir / 'checkpoints')
  _, params, config = checkpoint.load_planner(workdir)
  _, demo_params, demo_config = checkpoint.load_planner(DEMO)
  assert config.to_dict() == demo_config.to_dict()
  leaves, demo_leaves = (jax.tree.leaves(p) for p in (params, demo_params))
  assert len(leaves) == len(demo_leaves) > 0
  for leaf, demo_leaf in zip(leaves, demo_leaves):
    np.testing.assert_array_equal(leaf, demo_leaf)


def test_a_damaged_last_step_points_at_the_one_before(tmp_path):
  workdir = tmp_path / 'demo'
  shutil.copytree(DEMO, workdir)
  kept = workdir / 'checkpoints'
  kept.mkdir()
  for step in ('500', '750'):
    shutil.copytree(workdir / 'best' / STEP, kept / step)
  shutil.rmtree(workdir / 'best')
  damaged = kept / '750' / 'ema' / '_sharding'
  raw = bytearray(damaged.read_bytes())
  raw[10:30] = b'\xff' * 20
  damaged.write_bytes(bytes(raw))
  with pytest.raises(checkpoint.CheckpointRestoreError) as error:
    checkpoint.load_planner(workdir)
  message = str(error.value)
  assert message.startswith(f'checkpoint {kept}/750 cannot be restored: '
                            f'the file {damaged} is damaged')
  assert f'Steps on disk in {kept}: [500, 750]' in message
  assert (f"Move {kept}/750 out of {kept} and checkpoint='{workdir}' loads "
          f'step 500 of {kept}') in message


def test_ict_takes_its_total_steps_from_the_run_length():
  config = checkpoint.load_planner(DEMO)[2]
  config.generative.loss = 'ict'
  config.generative.ict.total_steps = None
  config.num_train_steps = 321
  ict = lambda c: checkpoint.generative_config(c).consistency.ict
  assert ict(config).total_steps == 321
  assert config.generative.ict.total_steps is None  # the config is kept
  config.generative.ict.total_steps = 40
  assert ict(config).total_steps == 40


def test_the_saved_config_reads_back_and_leaves_no_temporary(tmp_path):
  config = checkpoint.load_planner(DEMO)[2]
  workdir = tmp_path / 'new' / 'run'
  checkpoint.save_config(workdir, config)
  assert sorted(p.name for p in workdir.iterdir()) == [checkpoint.CONFIG_FILE]
  saved = json.loads((workdir / checkpoint.CONFIG_FILE).read_text())
  assert saved == json.loads(config.to_json_best_effort())
  config.num_train_steps = 7
  checkpoint.save_config(workdir, config)  # replaces the earlier one
  assert json.loads((workdir / checkpoint.CONFIG_FILE).read_text())[
      'num_train_steps'] == 7
