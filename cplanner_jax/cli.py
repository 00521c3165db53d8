"""What every absl command line of the package shares."""

from __future__ import annotations

import logging
import os
from typing import Mapping


def quiet_logging() -> None:
  """Keeps a command's output to what a user needs.

  absl's `app.run` turns Python logging on at INFO, so on a CPU machine
  every command would open with "Unable to initialize backend 'tpu'", and
  Orbax and TFDS would log every manager option and file they touch: noise
  to a user (the device in use, the progress and the results are printed
  where they matter). Warnings and errors still show.
  """
  from absl import logging as absl_logging  # pylint: disable=g-import-not-at-top
  absl_logging.set_verbosity(absl_logging.WARNING)
  logging.getLogger('jax._src.xla_bridge').setLevel(logging.WARNING)


def initialize_distributed() -> None:
  """Joins a multi-process run if the environment describes one
  (`distributed_kwargs`)."""
  import jax  # pylint: disable=g-import-not-at-top
  kwargs = distributed_kwargs(os.environ)
  if kwargs is None:
    return
  if os.environ.get('JAX_PLATFORMS', '') in ('', 'cpu'):
    # CPU devices of different processes talk through gloo.
    jax.config.update('jax_cpu_collectives_implementation', 'gloo')
  jax.distributed.initialize(**kwargs)


def distributed_kwargs(env: Mapping[str, str]) -> dict | None:
  """`jax.distributed.initialize`'s arguments for the run `env` describes;
  None for a single process:
    * `CPLANNER_COORDINATOR`, `CPLANNER_NUM_PROCESSES`, `CPLANNER_PROCESS_ID`
      (the local launchers), or
    * SLURM with more than one task: `jax.distributed.initialize()` reads
      the coordinator and process ids from SLURM's variables itself; the
      GPUs each task drives are `slurm_local_device_ids`.
  """
  if 'CPLANNER_COORDINATOR' in env:
    return dict(coordinator_address=env['CPLANNER_COORDINATOR'],
                num_processes=int(env['CPLANNER_NUM_PROCESSES']),
                process_id=int(env['CPLANNER_PROCESS_ID']))
  if int(env.get('SLURM_NTASKS', '1')) > 1:
    devices = slurm_local_device_ids(env)
    return {} if devices is None else {'local_device_ids': devices}
  return None


def slurm_local_device_ids(env: Mapping[str, str]) -> list[int] | None:
  """The GPUs a SLURM task drives (CUDA ordinals among those it sees): the
  ones SLURM bound to it (`--gpus-per-task`), else its node's GPUs split
  evenly over the node's tasks in `SLURM_LOCALID` order, so that one task
  per node drives every GPU of its node.

  Without this, `jax.distributed.initialize` gives the task of local id k
  GPU k alone: one task per node would drive one GPU of each node.

  Returns None (JAX's own choice, harmless there) for a CPU run or where
  SLURM allocated no GPU (neither `CUDA_VISIBLE_DEVICES` nor
  `SLURM_GPUS_ON_NODE` set).

  Raises:
    ValueError: the node's GPUs do not split evenly over its tasks.
  """
  if env.get('JAX_PLATFORMS', '') == 'cpu':
    return None
  if 'CUDA_VISIBLE_DEVICES' in env:
    num_gpus = len([d for d in env['CUDA_VISIBLE_DEVICES'].split(',')
                    if d.strip()])
  elif 'SLURM_GPUS_ON_NODE' in env:
    num_gpus = int(env['SLURM_GPUS_ON_NODE'])
  else:
    return None
  if not num_gpus:
    return None
  if env.get('SLURM_GPUS_PER_TASK'):
    # SLURM made only this task's GPUs visible to it.
    return list(range(num_gpus))
  local_tasks = _slurm_tasks_on_this_node(env)
  if num_gpus % local_tasks:
    node = env.get('SLURMD_NODENAME', env.get('SLURM_NODEID', '?'))
    raise ValueError(
        f'SLURM put {local_tasks} tasks on node {node} with {num_gpus} '
        'GPUs, which do not split evenly: run one task per node (each '
        'drives all of its GPUs) or one per GPU (--ntasks-per-node equal '
        'to --gpus-per-node)')
  per_task = num_gpus // local_tasks
  first = int(env.get('SLURM_LOCALID', '0')) * per_task
  return list(range(first, first + per_task))


def _slurm_tasks_on_this_node(env: Mapping[str, str]) -> int:
  """Tasks of this job step on this node, from SLURM's compressed list of
  tasks per node ('2(x3),1': 2 on each of the first 3 nodes, 1 on the
  4th)."""
  spec = (env.get('SLURM_STEP_TASKS_PER_NODE') or
          env.get('SLURM_TASKS_PER_NODE') or
          env.get('SLURM_NTASKS_PER_NODE') or '1')
  per_node = []
  for part in spec.split(','):
    count, _, repeat = part.partition('(x')
    per_node += [int(count)] * int(repeat.rstrip(')') or 1)
  node = int(env.get('SLURM_NODEID', '0'))
  return per_node[node] if node < len(per_node) else per_node[-1]
