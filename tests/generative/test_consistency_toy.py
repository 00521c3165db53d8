"""One-step samples of a 2-D bimodal toy: which losses cover both modes?

The toy (data, MLP, jitted training loop, scoring) is
`benchmarks/consistency_toy.py`, run here from its path (in a subprocess)
so that the test and the benchmark's table run the same code. One seed, fixed keys: the run is
deterministic. Thresholds come from seeds 0-4 at these budgets (see the
module constants) with margin.
"""

import json
import pathlib
import subprocess
import sys

import pytest

from tests import xla_helpers

_PATH = (pathlib.Path(__file__).resolve().parents[2] / 'benchmarks' /
         'consistency_toy.py')
SEED = 0  # with the toy's default ToyConfig: 1500 steps, teacher 1000


@pytest.fixture(scope='module')
def rows():
  """The toy's rows, run in a subprocess with XLA's optimisations on
  (tests/xla_helpers.py): its 1,500-step loops run far more than compile."""
  # Registered before it runs: dataclasses look their module up.
  code = (f'import importlib.util, json, sys\n'
          f'spec = importlib.util.spec_from_file_location("consistency_toy", '
          f'{str(_PATH)!r})\n'
          f'toy = importlib.util.module_from_spec(spec)\n'
          f'sys.modules[spec.name] = toy\n'
          f'spec.loader.exec_module(toy)\n'
          f'rows = toy.run(toy.ToyConfig(), {SEED})\n'
          f'print(json.dumps(rows, default=float))\n')
  out = subprocess.run([sys.executable, '-c', code], check=True,
                       capture_output=True, text=True,
                       env=xla_helpers.optimised_env())
  return {row['loss']: row for row in json.loads(out.stdout.splitlines()[-1])}


def _show(row):
  return (f"{row['loss']}: A {100 * row['mode_a']:.1f} %, B "
          f"{100 * row['mode_b']:.1f} %, neither {100 * row['neither']:.1f}"
          f" %, mode-average {100 * row['mode_average']:.1f} %")


@pytest.mark.slow
def test_edm_teacher_with_dpm_solver_covers_both_modes(rows):
  row = rows['edm (dpm-solver++ 10)']
  print(_show(row))
  assert row['mode_a'] > 0.4 and row['mode_b'] > 0.4, _show(row)
  assert row['neither'] < 0.1, _show(row)


@pytest.mark.slow
@pytest.mark.parametrize('loss', ['ict', 'distill'])
def test_ict_and_distill_one_step_samples_cover_both_modes(rows, loss):
  row = rows[loss]
  print(_show(row))
  assert row['mode_a'] >= 0.25 and row['mode_b'] >= 0.25, _show(row)
  assert row['neither'] < 0.3, _show(row)


@pytest.mark.slow
def test_recon_one_step_samples_as_measured(rows):
  """Not that it works: what it does. With this budget the paper's loss
  reaches both modes, but unevenly and with more samples between them
  than iCT's (seeds 0-4: neither 18-47 %, a mode as low as 12 %); they do
  not pile up at the modes' average (within 0.25 of the origin: < 10 %)."""
  row = rows['recon']
  print(_show(row))
  assert row['mode_average'] < 0.2, _show(row)
  assert row['neither'] > rows['ict']['neither'], (_show(row),
                                                   _show(rows['ict']))
