"""What every absl command line of the package shares."""

from __future__ import annotations

import logging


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
