"""XLA flags of the test run.

Tests compile far more than they run, and their programs are small: XLA's
CPU backend optimisations measured about 40 % of a compile-bound test's time
(the consistency learning test: 189 s -> 107 s of CPU). `compile_fast` turns
them off for the test processes and the subprocesses they start (which
append their own flags); `optimised` turns them back on for the processes
started inside it.
"""

import contextlib
import os

FAST_COMPILE = ('--xla_backend_optimization_level=0 '
                '--xla_llvm_disable_expensive_passes=true')


def _own_flags() -> str:
  return os.environ.get('XLA_FLAGS', '').replace(FAST_COMPILE, '').strip()


def compile_fast() -> None:
  """Must run before jax starts its backend."""
  os.environ['XLA_FLAGS'] = f'{_own_flags()} {FAST_COMPILE}'.strip()


def optimised_env() -> dict:
  """The environment with the caller's own flags, for a subprocess that
  runs more than it compiles."""
  return dict(os.environ, XLA_FLAGS=_own_flags())


@contextlib.contextmanager
def optimised():
  """The caller's own flags for processes started inside: the scenario
  generator's workers run one small program a thousand times, and
  unoptimised code made generation 16 % slower (measured)."""
  fast = os.environ.get('XLA_FLAGS', '')
  os.environ['XLA_FLAGS'] = _own_flags()
  try:
    yield
  finally:
    os.environ['XLA_FLAGS'] = fast
