"""Generated scenes against real WOMD ones: the realism table of issue 12.

    .venv/bin/python benchmarks/suite_statistics.py [--num 200] [--seed 7]
        [--workers 2] [--data 'DIR/validation.tfrecord@K'] [--real SPEC ...]

Generated scenarios come from `--data` (read back through the project's
reader, i.e. exactly what training sees) or are generated in-process
(validation split, `--seed`). Real scenarios are the shared records in
../shared/data/womd/ (skipped when absent; never copied) plus any `--real`
record spec (tf.Example or Scenario protos, e.g. a WOMD shard). Each row is
the median over scenes, p10-p90 in brackets, or the share of scenes; the
ratio is generated / real. The statistics are defined in
`cplanner_jax/scenarios/statistics.py`. Prints a markdown table and writes
benchmarks/results/suite_statistics.json.
"""

import argparse
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax.data import reader  # noqa: E402
from cplanner_jax.scenarios import generate, statistics  # noqa: E402

WOMD = ROOT.parent / 'shared' / 'data' / 'womd'
SHARED = ('motion_data_one_example.tfrecord',
          'motion_data_one_scenario.tfrecord', 'womd_scenario_input.tfrecord')

# (statistic, label, how it is summarised: median or share of scenes)
ROWS = (
    ('objects', 'objects valid in some frame', 'median'),
    ('valid_current', 'objects valid at frame 10', 'median'),
    ('vehicle_share', 'vehicle share of objects', 'mean'),
    ('pedestrian_share', 'pedestrian share of objects', 'mean'),
    ('cyclist_share', 'cyclist share of objects', 'mean'),
    ('sdc_speed_current', 'SDC speed at frame 10 (m/s)', 'median'),
    ('sdc_stopped_current', 'SDC stopped at frame 10 (share)', 'share'),
    ('sdc_peak_accel', 'SDC peak \\|accel\\|, 0.5 s smoothed (m/s^2)', 'median'),
    ('sdc_peak_jerk', 'SDC peak \\|jerk\\|, smoothed (m/s^3)', 'median'),
    ('lane_polylines', 'lane polylines within 50 m', 'median'),
    ('lane_m', 'lane-centre metres within 50 m', 'median'),
    ('road_edge_m', 'road edge within 50 m (m)', 'median'),
    ('lane_share_freeway', 'freeway share of lane metres', 'mean'),
    ('lane_share_bike', 'bike-lane share of lane metres', 'mean'),
    ('has_stop_sign', 'scenes with a stop sign (share)', 'share'),
    ('has_crosswalk', 'scenes with a crosswalk (share)', 'share'),
    ('min_vehicle_gap', 'smallest gap between vehicle boxes at frame 10 (m)',
     'median'),
    ('nearest_object', 'nearest object to the SDC at frame 10 (m)', 'median'),
)


def summarise(stats: list[dict]) -> dict:
  out = {}
  for key, _, how in ROWS:
    vals = np.array([s[key] for s in stats], np.float64)
    vals = vals[np.isfinite(vals)]
    if not len(vals):
      out[key] = {'value': float('nan'), 'n': 0}
      continue
    value = float(np.median(vals)) if how == 'median' else float(vals.mean())
    out[key] = {'value': value, 'p10': float(np.percentile(vals, 10)),
                'p90': float(np.percentile(vals, 90)), 'n': int(len(vals))}
  return out


def _cell(summary, key, how):
  s = summary[key]
  if not s['n']:
    return 'n/a'
  if how == 'median':
    return f"{s['value']:.2f} [{s['p10']:.2f}-{s['p90']:.2f}]"
  return f"{s['value']:.0%}"


def table(generated: dict, real: dict, num_gen: int, num_real: int) -> str:
  lines = [f'| statistic | generated (n={num_gen}) | real (n={num_real}) '
           '| ratio |', '|---|---|---|---|']
  for key, label, how in ROWS:
    g, r = generated[key]['value'], real[key]['value']
    ratio = (f'{g / r:.2f}' if np.isfinite(g) and np.isfinite(r) and r != 0
             else 'n/a')
    lines.append(f'| {label} | {_cell(generated, key, how)} | '
                 f'{_cell(real, key, how)} | {ratio} |')
  return '\n'.join(lines)


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--num', type=int, default=200)
  parser.add_argument('--seed', type=int, default=7)
  parser.add_argument('--workers', type=int, default=2)
  parser.add_argument('--data', default=None)
  parser.add_argument('--real', nargs='*', default=[])
  parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                           'suite_statistics.json'))
  args = parser.parse_args()
  real_specs = [str(WOMD / n) for n in SHARED if (WOMD / n).exists()]
  real_specs += args.real
  real = [statistics.scenario_statistics(s) for spec in real_specs
          for s in reader.read_scenarios(spec)]
  if args.data:
    gen = [statistics.scenario_statistics(s)
           for s in reader.read_scenarios(args.data)]
  else:
    config = generate.load_config()
    gen = [statistics.scenario_statistics(s) for s, _ in generate.generate(
        'validation', args.num, args.seed, config, args.workers)]
  gen_summary, real_summary = summarise(gen), summarise(real)
  print(table(gen_summary, real_summary, len(gen), len(real)))
  write_results(args.out, {
      'generated': gen_summary, 'real': real_summary,
      'real_per_scene': real, 'real_specs': real_specs,
      'num_generated': len(gen), 'num_real': len(real),
      'generated_source': args.data or f'validation seed {args.seed}'})


if __name__ == '__main__':
  main()
