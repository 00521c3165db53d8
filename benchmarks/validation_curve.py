"""Has training converged? The closed-loop validation curve of trained workdirs.

    .venv/bin/python benchmarks/validation_curve.py runs/demo_consistency_seed0 \
        [runs/demo_consistency_seed1 ...] [--out benchmarks/results/validation_curve.json]

Reads each workdir's `metrics.jsonl` (the trainer's closed-loop validation
on the selection split, written every `eval_every` steps) and `config.json`
(the number of validation scenarios), and reports per evaluation: OR, CR,
PR, mAR and failure (%), the change of each rate from the evaluation before
with the standard error of that change (two independent binomial rates on n
scenarios: sqrt(p1 (1 - p1) / n + p2 (1 - p2) / n); every evaluation reads
the same scenarios, so the paired change's true error is smaller and this
one errs towards calling a curve flat), and whether the curve
has flattened: the issue's rule, the last change of every rate below its
standard error. PR is a mean of per-episode ratios, not a rate; it is
reported with its change but the flattening rule reads the rates (OR, CR,
failure, and mAR, itself a mean of rates).
Trains nothing and runs no rollout. Prints a table and writes JSON.
"""

import argparse
import json
import math
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from benchmarks._results import read_jsonl, write_results  # noqa: E402

RATES = ('OR', 'CR', 'failure', 'mAR')
COLUMNS = ('OR', 'CR', 'PR', 'mAR', 'failure')


def _validation_rows(workdir: pathlib.Path) -> list[dict]:
  path = workdir / 'metrics.jsonl'
  if not path.exists():
    raise SystemExit(f'{path}: no such file (is {workdir} a training '
                     'workdir?)')
  rows = []
  for number, row in read_jsonl(path):
    if row.get('kind') == 'validation':
      missing = [c for c in COLUMNS if c not in row]
      if missing:
        raise SystemExit(f'{path}:{number}: validation row without '
                         f'{missing}')
      rows.append(row)
  return rows


def _num_scenarios(workdir: pathlib.Path) -> int:
  path = workdir / 'config.json'
  try:
    return int(json.loads(path.read_text())['validation']['num_scenarios'])
  except (OSError, KeyError, TypeError, ValueError) as e:
    raise SystemExit(f'{path}: cannot read validation.num_scenarios '
                     f'({e!r})') from e


def change_standard_error(p1: float, p2: float, n: int) -> float:
  """Standard error (in points) of the change between two rates in % on n."""
  a, b = p1 / 100.0, p2 / 100.0
  return 100.0 * math.sqrt(max(a * (1 - a), 0.0) / n
                           + max(b * (1 - b), 0.0) / n)


def is_flat(change: float, standard_error: float) -> bool:
  """The issue's rule for one rate: its change below its standard error.
  A rate that did not move at all is flat too, even at 0 or 100 % where the
  binomial error is 0 (the float tolerance absorbs the JSON's rounding)."""
  return abs(change) < standard_error or abs(change) < 1e-9


def curve(workdir: pathlib.Path) -> dict:
  rows = _validation_rows(workdir)
  n = _num_scenarios(workdir)
  points = []
  for i, row in enumerate(rows):
    point = {'step': row['step'], **{c: row[c] for c in COLUMNS}}
    if i:
      before = rows[i - 1]
      point['change'] = {c: row[c] - before[c] for c in COLUMNS}
      point['change_se'] = {c: change_standard_error(before[c], row[c], n)
                            for c in RATES}
    points.append(point)
  last = points[-1] if len(points) > 1 else None
  flattened = None
  if last is not None:
    flattened = all(is_flat(last['change'][c], last['change_se'][c])
                    for c in RATES)
  best = {c: max(points, key=lambda p: p[c])['step'] if c in ('PR', 'mAR')
          else min(points, key=lambda p: p[c])['step'] for c in COLUMNS}
  return {'workdir': str(workdir), 'num_scenarios': n, 'points': points,
          'flattened': flattened, 'best_step': best}


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('workdirs', nargs='+')
  parser.add_argument('--out',
                      default='benchmarks/results/validation_curve.json')
  args = parser.parse_args()
  results = [curve(pathlib.Path(w)) for w in args.workdirs]

  print('| workdir | step | OR | CR | PR | mAR | failure | '
        'change OR / CR / failure / mAR (± its SE) |')
  print('|---|---|---|---|---|---|---|---|')
  for r in results:
    for p in r['points']:
      change = ''
      if 'change' in p:
        change = ', '.join(f'{p["change"][c]:+.1f} ± {p["change_se"][c]:.1f}'
                           for c in RATES)
      print(f'| {r["workdir"]} | {p["step"]} | {p["OR"]:.1f} | '
            f'{p["CR"]:.1f} | {p["PR"]:.1f} | {p["mAR"]:.1f} | '
            f'{p["failure"]:.1f} | {change} |')
  print()
  print('| workdir | n | flattened at the last evaluation | best step by '
        'failure | by mAR | by PR |')
  print('|---|---|---|---|---|---|')
  for r in results:
    print(f'| {r["workdir"]} | {r["num_scenarios"]} | {r["flattened"]} | '
          f'{r["best_step"]["failure"]} | {r["best_step"]["mAR"]} | '
          f'{r["best_step"]["PR"]} |')
  write_results(args.out, {'runs': results})


if __name__ == '__main__':
  main()
