"""The evaluator's summaries and tables: OR, CR, PR, mAR (%) from rows."""

from __future__ import annotations

import numpy as np

from cplanner_jax.sim.metrics import episode


def _aggregate(rows: list[dict], thresholds) -> dict:
  """Means in % over episodes (None without episodes)."""
  mean = lambda key: (100.0 * float(np.mean([r[key] for r in rows]))
                      if rows else None)
  out = {'count': len(rows), 'OR': mean('off_road'),
         'CR': mean('collision'), 'PR': mean('progress'),
         'mAR': mean('mAR'),
         # Episodes with a collision or an off-road event.
         'failure': (100.0 * float(np.mean([r['off_road'] or r['collision']
                                           for r in rows])) if rows else
                     None)}
  for x in thresholds:
    out[f'AR@{x}'] = mean(f'ar_{x}')
  return out


def summarize(rows: list[dict], thresholds=episode.ARRIVAL_THRESHOLDS
              ) -> dict:
  """`summary.json`'s metrics from the per-scenario rows: over all
  episodes, as the mean over the intention classes present, and per
  class."""
  overall = _aggregate(rows, thresholds)
  by_class = {name: _aggregate([r for r in rows if r['intention'] == name],
                               thresholds)
              for name in episode.INTENTIONS}
  present = [agg for agg in by_class.values() if agg['count']]
  keys = ['OR', 'CR', 'PR', 'mAR', 'failure'] + [f'AR@{x}'
                                                  for x in thresholds]
  class_mean = {k: (float(np.mean([a[k] for a in present])) if present
                    else None) for k in keys}
  class_mean['count'] = len(rows)
  class_mean['num_classes'] = len(present)
  return {'all': overall, 'intention_mean': class_mean,
          'per_intention': by_class}


def format_table(rows: list[tuple[str, dict]]) -> str:
  """A table shaped like the paper's (`docs/PAPER.md`), all numbers in %:
  one line per `(name, aggregate)` with episodes."""
  width = max([24] + [len(name) for name, _ in rows])
  head = (f'| {"method":<{width}} | {"episodes":>8} | {"OR":>6} | '
          f'{"CR":>6} | {"PR":>6} | {"mAR":>6} |')
  lines = [head, '|' + '|'.join('-' * (len(c)) for c in head.split('|')[1:-1])
           + '|']
  for name, agg in rows:
    if not agg['count']:
      continue
    lines.append(f'| {name:<{width}} | {agg["count"]:>8} | '
                 f'{agg["OR"]:>6.2f} | '
                 f'{agg["CR"]:>6.2f} | {agg["PR"]:>6.2f} | '
                 f'{agg["mAR"]:>6.2f} |')
  return '\n'.join(lines)
