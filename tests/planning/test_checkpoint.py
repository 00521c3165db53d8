"""Loading a checkpoint: a damaged one says which file and what to do; a
sound one loads without Orbax's or JAX's notices a user cannot act on."""

import logging
import pathlib
import shutil
import warnings

import jax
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
