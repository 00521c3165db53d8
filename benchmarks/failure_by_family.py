"""Where a planner fails: off-road, collision and progress per scenario
family, from evaluation outputs.

    .venv/bin/python benchmarks/failure_by_family.py \
        out/reproduce/consistency_1step/training_seed_{0,1,2}/seed_0 \
        [--data 'data_cache/suite/validation_500/validation.tfrecord*'] \
        [--out benchmarks/results/failure_by_family.json]

Each argument is an evaluator output directory (its `per_scenario.jsonl`;
`python -m cplanner_jax.evaluate` or the reproduction runner wrote it) of
generated scenarios, whose ids end in the family's code
(`scenarios/families/registry.py`). Prints, per directory and family, the
episodes, the off-road and collision counts and the mean progress (%),
and writes JSON. Two runs that fail at the same rate on different families
have learnt different things, which a table of totals hides. With
`--data` (the records the outputs evaluated), each family is split by
whether the SDC's log is at rest at the current frame (`', at rest'`): a
planner that starts from rest as if it were moving fails only there. Runs
no planner.
"""

from __future__ import annotations

import argparse
import collections
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import read_jsonl, write_results  # noqa: E402

from cplanner_jax.data import datatypes, reader  # noqa: E402
from cplanner_jax.scenarios.families import registry  # noqa: E402

CODES = {f.code: f.name for f in registry.REGISTRY}
# m/s: below it the SDC's log counts as at rest (a held car's logged speed
# is 0; a moving one's is metres a second).
AT_REST_SPEED = 0.1


def sdc_at_rest(scenario: datatypes.Scenario) -> bool:
  """The SDC's logged speed at the current frame is below AT_REST_SPEED."""
  t = datatypes.CURRENT_TIME_INDEX
  log, sdc = scenario.log_trajectory, int(scenario.sdc_index)
  return bool(np.hypot(np.asarray(log.vel_x)[sdc, t],
                       np.asarray(log.vel_y)[sdc, t]) < AT_REST_SPEED)


def starts_at_rest(spec: str) -> dict[str, bool]:
  """{scenario_id: `sdc_at_rest`} of the records `spec` names."""
  return {bytes(np.asarray(s.scenario_id)).rstrip(b'\0').decode():
          sdc_at_rest(s) for s in reader.read_scenarios(spec)}


def by_family(rows_path: pathlib.Path, at_rest: dict | None = None) -> dict:
  """{family: {episodes, off_road, collision, PR}} of one rows file; with
  `at_rest` ({scenario_id: bool}) the SDCs that start at rest count under
  'family, at rest'."""
  counts = collections.defaultdict(
      lambda: {'episodes': 0, 'off_road': 0, 'collision': 0, 'PR': 0.0})
  for number, row in read_jsonl(rows_path):
    code = row['scenario_id'].rsplit('-', 1)[-1]
    family = CODES.get(code)
    if family is None:
      raise SystemExit(f'{rows_path}:{number}: scenario_id '
                       f'{row["scenario_id"]!r} names no generated family')
    if at_rest is not None:
      if row['scenario_id'] not in at_rest:
        raise SystemExit(f'{rows_path}:{number}: scenario_id '
                         f'{row["scenario_id"]!r} is not in --data')
      if at_rest[row['scenario_id']]:
        family += ', at rest'
    entry = counts[family]
    entry['episodes'] += 1
    entry['off_road'] += bool(row['off_road'])
    entry['collision'] += bool(row['collision'])
    entry['PR'] += 100.0 * float(row['progress'])
  for entry in counts.values():
    entry['PR'] /= entry['episodes']
  return dict(sorted(counts.items()))


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
  parser.add_argument('outputs', nargs='+')
  parser.add_argument('--data', default='',
                      help='the records the outputs evaluated: split each '
                      'family by whether the SDC starts at rest')
  parser.add_argument('--out',
                      default='benchmarks/results/failure_by_family.json')
  args = parser.parse_args(argv)
  at_rest = starts_at_rest(args.data) if args.data else None
  tables = {}
  for directory in args.outputs:
    path = pathlib.Path(directory) / 'per_scenario.jsonl'
    if not path.exists():
      raise SystemExit(f'{path}: no such file (an evaluation output '
                       'directory holds per_scenario.jsonl)')
    tables[directory] = by_family(path, at_rest)
  families = sorted({f for t in tables.values() for f in t})
  print('off-road / collision episodes of the family\'s episodes, and PR %')
  print('| family | ' + ' | '.join(tables) + ' |')
  print('|---|' + '---|' * len(tables))
  for family in families:
    cells = []
    for table in tables.values():
      e = table.get(family)
      cells.append('-' if e is None else
                   f"{e['off_road']} / {e['collision']} of {e['episodes']}, "
                   f"{e['PR']:.0f}")
    print(f'| {family} | ' + ' | '.join(cells) + ' |')
  write_results(args.out, tables)


if __name__ == '__main__':
  main()
