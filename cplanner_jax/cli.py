"""What every absl command line of the package shares."""

from __future__ import annotations

import logging
import os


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
  """Joins a multi-process run if the environment describes one:
    * `CPLANNER_COORDINATOR`, `CPLANNER_NUM_PROCESSES`, `CPLANNER_PROCESS_ID`
      (the local launchers), or
    * SLURM with more than one task (`jax.distributed.initialize()` reads
      SLURM's own variables).
  """
  import jax  # pylint: disable=g-import-not-at-top
  env = os.environ
  if 'CPLANNER_COORDINATOR' in env:
    kwargs = dict(coordinator_address=env['CPLANNER_COORDINATOR'],
                  num_processes=int(env['CPLANNER_NUM_PROCESSES']),
                  process_id=int(env['CPLANNER_PROCESS_ID']))
  elif int(env.get('SLURM_NTASKS', '1')) > 1:
    kwargs = {}
  else:
    return
  if env.get('JAX_PLATFORMS', '') in ('', 'cpu'):
    # CPU devices of different processes talk through gloo.
    jax.config.update('jax_cpu_collectives_implementation', 'gloo')
  jax.distributed.initialize(**kwargs)
