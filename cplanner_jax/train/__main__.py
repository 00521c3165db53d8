"""`python -m cplanner_jax.train --config configs/<name>.py --workdir DIR`.

Restarting the same command resumes from the workdir's latest checkpoint.
Several processes (`launch/train_local.sh`, `launch/train_slurm.sh`) join
one `jax.distributed` run when the launcher's environment says so:
  * `CPLANNER_COORDINATOR`, `CPLANNER_NUM_PROCESSES`, `CPLANNER_PROCESS_ID`
    (the local launcher), or
  * SLURM with more than one task (`jax.distributed.initialize()` reads
    SLURM's own variables).
"""

from __future__ import annotations

import os

from absl import app
from absl import flags
from ml_collections import config_flags

from cplanner_jax import cli

config_flags.DEFINE_config_file('config', None, 'training config file',
                                lock_config=True)
flags.DEFINE_string('workdir', None, 'checkpoints, logs and the config')
flags.mark_flags_as_required(['config', 'workdir'])


def initialize_distributed() -> None:
  """Joins a multi-process run if the environment describes one."""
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


def main(argv):
  del argv
  cli.quiet_logging()
  initialize_distributed()
  from cplanner_jax.train import trainer  # pylint: disable=g-import-not-at-top
  try:
    trainer.train(flags.FLAGS.config, flags.FLAGS.workdir)
  except (trainer.TrainingDivergedError, FileNotFoundError) as error:
    raise SystemExit(str(error)) from None


if __name__ == '__main__':
  app.run(main)
