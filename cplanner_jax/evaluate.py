"""The evaluator's command line: a config file to a run.

    python -m cplanner_jax.evaluate --config configs/evaluate.py \
        [--config.policy.name=consistency --config.policy.checkpoint=DIR]
    python -m cplanner_jax.evaluate --config configs/reproduce.py

An evaluation config (`configs/evaluate.py`) runs `evaluation.evaluate`; a
reproduction config (one with `methods`, `configs/reproduce.py`) runs the
table's every method and seed (`evaluation.reproduce.run`). The library is
`cplanner_jax.evaluation`; this module only turns flags into a config and
an error into a one-line exit.
"""

from __future__ import annotations

from cplanner_jax import cli
from cplanner_jax import evaluation
from cplanner_jax.evaluation import reproduce
from cplanner_jax.planning import checkpoint


def main(argv):
  del argv
  from absl import flags  # pylint: disable=g-import-not-at-top
  cli.quiet_logging()
  cli.initialize_distributed()
  config = flags.FLAGS.config
  try:
    if reproduce.is_reproduce_config(config):
      reproduce.run(config)
    else:
      evaluation.evaluate(config)
  except (evaluation.NoScenariosError, evaluation.CheckpointError,
          FileNotFoundError, checkpoint.CheckpointRestoreError) as error:
    raise SystemExit(f'evaluate: {error}') from None


if __name__ == '__main__':
  from absl import app  # pylint: disable=g-import-not-at-top
  from absl import flags  # pylint: disable=g-import-not-at-top
  from ml_collections import config_flags  # pylint: disable=g-import-not-at-top

  config_flags.DEFINE_config_file('config', None, 'evaluation config file',
                                  lock_config=True)
  flags.mark_flags_as_required(['config'])
  app.run(main)
