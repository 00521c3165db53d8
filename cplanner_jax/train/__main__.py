"""`python -m cplanner_jax.train --config configs/<name>.py --workdir DIR`.

Restarting the same command resumes from the workdir's latest checkpoint.
Several processes (`launch/train_local.sh`, `launch/train_slurm.sh`) join
one `jax.distributed` run when the launcher's environment says so
(`cli.initialize_distributed`).
"""

from __future__ import annotations

from absl import app
from absl import flags
from ml_collections import config_flags

from cplanner_jax import cli

config_flags.DEFINE_config_file('config', None, 'training config file',
                                lock_config=True)
flags.DEFINE_string('workdir', None, 'checkpoints, logs and the config')
flags.mark_flags_as_required(['config', 'workdir'])


def main(argv):
  del argv
  cli.quiet_logging()
  cli.initialize_distributed()
  from cplanner_jax.planning import checkpoint  # pylint: disable=g-import-not-at-top
  from cplanner_jax.train import trainer  # pylint: disable=g-import-not-at-top
  try:
    trainer.train(flags.FLAGS.config, flags.FLAGS.workdir)
  except (trainer.TrainingDivergedError, checkpoint.CheckpointRestoreError,
          FileNotFoundError) as error:
    raise SystemExit(str(error)) from None


if __name__ == '__main__':
  app.run(main)
