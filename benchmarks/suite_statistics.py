"""Statistics of generated scenarios next to the three real WOMD records.

    .venv/bin/python benchmarks/suite_statistics.py [--num 96] [--workers 2]
        [--data 'DIR/validation.tfrecord@K']

Generated scenarios come from `--data` (read back through the project's
reader, i.e. exactly what training sees) or are generated in-process
(validation split, seed 0). Real scenarios are read from
../shared/data/womd/ (skipped when absent; never copied). Prints a markdown
table and writes benchmarks/results/suite_statistics.json.
"""

import argparse
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax.data import reader  # noqa: E402
from cplanner_jax.data.datatypes import CURRENT_TIME_INDEX, MapType  # noqa: E402
from cplanner_jax.scenarios import generate  # noqa: E402

WOMD = ROOT.parent / 'shared' / 'data' / 'womd'
REAL = ('motion_data_one_example.tfrecord', 'motion_data_one_scenario.tfrecord',
        'womd_scenario_input.tfrecord')


def scenario_stats(scenario) -> dict:
  traj = scenario.log_trajectory
  valid = np.asarray(traj.valid)
  meta = scenario.object_metadata
  present = valid.any(1)
  types = np.asarray(meta.object_types)[present]
  sdc = int(np.argmax(np.asarray(meta.is_sdc)))
  speed = np.hypot(np.asarray(traj.vel_x)[sdc], np.asarray(traj.vel_y)[sdc])
  sdc_valid = valid[sdc]
  rg = scenario.roadgraph_points
  rg_valid = np.asarray(rg.valid)
  edge = np.asarray(rg.is_road_edge)
  x, y, ids = (np.asarray(a) for a in (rg.x, rg.y, rg.ids))
  seg = np.hypot(np.diff(x), np.diff(y))
  same = edge[1:] & edge[:-1] & (ids[1:] == ids[:-1])
  return {
      'objects': int(present.sum()),
      'valid_current': int(valid[:, CURRENT_TIME_INDEX].sum()),
      'sdc_speed_current': float(speed[CURRENT_TIME_INDEX]),
      'sdc_speed_mean': float(speed[sdc_valid].mean()),
      'roadgraph_points': int(rg_valid.sum()),
      'road_edge_m': float(seg[same].sum()),
      'lane_points': int((rg_valid & (np.asarray(rg.types) ==
                                      MapType.LANE_SURFACE_STREET)).sum()),
      'vehicle': float((types == 1).mean()),
      'pedestrian': float((types == 2).mean()),
      'cyclist': float((types == 3).mean()),
  }


COLUMNS = ('objects', 'valid_current', 'sdc_speed_current', 'sdc_speed_mean',
           'roadgraph_points', 'road_edge_m', 'vehicle', 'pedestrian',
           'cyclist')


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--num', type=int, default=96)
  parser.add_argument('--workers', type=int, default=2)
  parser.add_argument('--data', default=None)
  parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                           'suite_statistics.json'))
  args = parser.parse_args()
  rows = {}
  for name in REAL:
    path = WOMD / name
    if path.exists():
      scenario = next(iter(reader.read_scenarios(str(path))))
      rows[f'WOMD {scenario.id}'] = scenario_stats(scenario)
  if args.data:
    gen = [scenario_stats(s) for s in reader.read_scenarios(args.data)]
    families = None
  else:
    config = generate.load_config()
    gen, families = [], {}
    for scenario, info in generate.generate('validation', args.num, 0, config,
                                            args.workers):
      stats = scenario_stats(scenario)
      gen.append(stats)
      families.setdefault(info['family'], []).append(stats)
  summary = {}
  for key in COLUMNS:
    vals = np.array([g[key] for g in gen])
    summary[key] = {'mean': float(vals.mean()), 'min': float(vals.min()),
                    'max': float(vals.max())}
  print('| source | objects | valid @10 | SDC speed @10 (m/s) | SDC mean speed '
        '| roadgraph pts | road-edge m | vehicle | pedestrian | cyclist |')
  print('|---|---|---|---|---|---|---|---|---|---|')
  fmt = lambda k, v: (f'{v:.0%}' if k in ('vehicle', 'pedestrian', 'cyclist')
                      else f'{v:.1f}' if 'speed' in k else f'{v:.0f}')
  for name, row in rows.items():
    print(f'| {name} | ' + ' | '.join(fmt(k, row[k]) for k in COLUMNS) + ' |')
  print(f'| generated (n={len(gen)}) mean | ' + ' | '.join(
      fmt(k, summary[k]['mean']) for k in COLUMNS) + ' |')
  print('| generated min-max | ' + ' | '.join(
      f"{fmt(k, summary[k]['min'])}-{fmt(k, summary[k]['max'])}"
      for k in COLUMNS) + ' |')
  per_family = {}
  if families:
    for fam, stats in sorted(families.items()):
      per_family[fam] = {k: float(np.mean([s[k] for s in stats]))
                         for k in COLUMNS}
      print(f'| {fam} (n={len(stats)}) | ' + ' | '.join(
          fmt(k, per_family[fam][k]) for k in COLUMNS) + ' |')
  write_results(args.out, {
      'real': rows, 'generated': summary, 'per_family': per_family,
      'num_generated': len(gen)})


if __name__ == '__main__':
  main()
