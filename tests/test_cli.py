"""Which GPUs each SLURM task drives (`cli.slurm_local_device_ids`), with
SLURM's environment faked: no cluster and no GPU needed."""

import os
import pathlib
import subprocess
import sys

import jax
import pytest

from cplanner_jax import cli

ROOT = pathlib.Path(__file__).resolve().parents[1]


def slurm_env(tasks_per_node: str, local_id: int, node_id: int = 0,
              **extra) -> dict:
  """The variables SLURM documents `srun` setting in one task of a job
  step (those JAX and `cli` read), plus `extra`."""
  per_node = []
  for part in tasks_per_node.split(','):
    count, _, repeat = part.partition('(x')
    per_node += [int(count)] * int(repeat.rstrip(')') or 1)
  env = {'SLURM_JOB_ID': '4242', 'SLURM_STEP_NODELIST': 'gpu[01-04]',
         'SLURM_STEP_NUM_NODES': str(len(per_node)),
         'SLURM_NTASKS': str(sum(per_node)),
         'SLURM_STEP_TASKS_PER_NODE': tasks_per_node,
         'SLURM_NODEID': str(node_id), 'SLURM_LOCALID': str(local_id),
         'SLURM_PROCID': str(sum(per_node[:node_id]) + local_id)}
  env.update(extra)
  return env


def test_one_task_per_node_drives_every_gpu_of_its_node():
  for node in range(4):
    env = slurm_env('1(x4)', 0, node, CUDA_VISIBLE_DEVICES='0,1,2,3,4,5,6,7')
    assert cli.slurm_local_device_ids(env) == list(range(8))
  # SLURM's count where it sets no CUDA_VISIBLE_DEVICES.
  env = slurm_env('1(x2)', 0, 1, SLURM_GPUS_ON_NODE='4')
  assert cli.slurm_local_device_ids(env) == [0, 1, 2, 3]


def test_several_tasks_per_node_share_its_gpus_by_local_id():
  gpus = {'CUDA_VISIBLE_DEVICES': '0,1,2,3'}
  # One task per GPU: JAX's own assignment.
  assert [cli.slurm_local_device_ids(slurm_env('4(x2)', k, 1, **gpus))
          for k in range(4)] == [[0], [1], [2], [3]]
  assert [cli.slurm_local_device_ids(slurm_env('2,2', k, 0, **gpus))
          for k in range(2)] == [[0, 1], [2, 3]]
  # An uneven step: 2 tasks on each of the first 3 nodes, 1 on the 4th.
  assert cli.slurm_local_device_ids(
      slurm_env('2(x3),1', 0, 3, **gpus)) == [0, 1, 2, 3]
  with pytest.raises(ValueError, match='3 tasks on node 0 with 4 GPUs'):
    cli.slurm_local_device_ids(slurm_env('3', 1, **gpus))


def test_gpus_bound_per_task_are_all_driven():
  # --gpus-per-task=2: SLURM shows each task its own two GPUs.
  env = slurm_env('4', 3, SLURM_GPUS_PER_TASK='2', CUDA_VISIBLE_DEVICES='6,7')
  assert cli.slurm_local_device_ids(env) == [0, 1]


def test_cpu_runs_and_gpu_less_allocations_leave_jax_its_default():
  assert cli.slurm_local_device_ids(slurm_env('2', 1)) is None
  assert cli.slurm_local_device_ids(slurm_env(
      '2', 1, JAX_PLATFORMS='cpu', CUDA_VISIBLE_DEVICES='0,1')) is None
  assert cli.slurm_local_device_ids(
      slurm_env('2', 1, CUDA_VISIBLE_DEVICES='')) is None


def test_initialize_distributed_passes_the_devices_to_jax(monkeypatch):
  calls = []
  monkeypatch.setattr(jax.distributed, 'initialize',
                      lambda **kwargs: calls.append(kwargs))
  for name in ('CPLANNER_COORDINATOR', 'SLURM_GPUS_PER_TASK'):
    monkeypatch.delenv(name, raising=False)
  env = slurm_env('1(x2)', 0, 1, CUDA_VISIBLE_DEVICES='0,1,2,3',
                  JAX_PLATFORMS='cuda')
  for name, value in env.items():
    monkeypatch.setenv(name, value)
  cli.initialize_distributed()
  assert calls == [{'local_device_ids': [0, 1, 2, 3]}]

  # A single SLURM task joins nothing (it sees every GPU of its node).
  monkeypatch.setenv('SLURM_NTASKS', '1')
  cli.initialize_distributed()
  assert len(calls) == 1


def test_jax_keeps_the_devices_and_reads_the_rest_from_slurm(monkeypatch):
  """What `jax.distributed.initialize` does with them: without
  `local_device_ids` it binds the task of local id k to GPU k alone; given
  them, it keeps them and still takes coordinator and ranks from SLURM.
  (JAX's internal detection step, the one `initialize` calls.)"""
  clusters = pytest.importorskip('jax._src.clusters')
  env = slurm_env('1(x2)', 0, 1, CUDA_VISIBLE_DEVICES='0,1,2,3')
  for name, value in env.items():
    monkeypatch.setenv(name, value)
  detect = clusters.ClusterEnv.auto_detect_unset_distributed_params
  _, _, _, default = detect(None, None, None, None, None, 300)
  assert list(default) == [0]  # one GPU of four
  ours = cli.distributed_kwargs(env)['local_device_ids']
  address, count, rank, devices = detect(None, None, None, ours, None, 300)
  assert list(devices) == [0, 1, 2, 3]
  assert address.startswith('gpu01:') and (count, rank) == (2, 1)


def _run_script(tmp_path, submit_dir, **env):
  """launch/train_slurm.sh under a fake `srun` that records its working
  directory and arguments."""
  script = ROOT / 'launch' / 'train_slurm.sh'
  bin_dir = tmp_path / 'bin'
  bin_dir.mkdir(exist_ok=True)
  record = tmp_path / 'srun.txt'
  record.unlink(missing_ok=True)
  (bin_dir / 'srun').write_text(
      f'#!/bin/sh\necho "$PWD $*" > {record}\n')
  (bin_dir / 'srun').chmod(0o755)
  done = subprocess.run(
      ['bash', str(script), '--config', 'configs/demo.py', '--workdir', 'w'],
      env={**os.environ, 'PATH': f'{bin_dir}:{os.environ["PATH"]}',
           'SLURM_SUBMIT_DIR': str(submit_dir), **env},
      capture_output=True, text=True, timeout=60)
  return done, (record.read_text().strip() if record.exists() else None)


def test_the_slurm_script_runs_the_trainer_from_the_submit_directory(
    tmp_path):
  root = ROOT
  done, srun = _run_script(tmp_path, root, PYTHON=sys.executable)
  assert done.returncode == 0, done.stderr
  assert srun == (f'{root} --kill-on-bad-exit=1 {sys.executable} -m '
                  'cplanner_jax.train --config configs/demo.py --workdir w')

  done, srun = _run_script(tmp_path, tmp_path, PYTHON=sys.executable)
  assert done.returncode == 2 and srun is None
  assert 'submit from the repository root' in done.stderr

  done, srun = _run_script(tmp_path, root, PYTHON='no/such/python')
  assert done.returncode == 2 and srun is None
  assert 'no Python at PYTHON=no/such/python' in done.stderr
