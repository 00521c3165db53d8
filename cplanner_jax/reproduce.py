"""The reproduction table: every method of `configs/reproduce.py`, 3 seeds.

    python -m cplanner_jax.evaluate --config configs/reproduce.py

For each method and evaluation seed it runs `evaluate.evaluate` (outputs in
`output_dir/<method>/seed_<s>/`, resumed where rows are already written),
then reports OR / CR / PR as mean ± std over the seeds (sample std, ddof 1),
mAR, and the same over the mean of the intention classes. A learned method
whose checkpoint is absent is listed as not run. A deterministic policy
(expert, constant velocity, the regression heads) gives the same rows for
every seed, so with `skip_deterministic_seeds` it is evaluated once and its
std is 0 by construction.

Writes `reproduce.json` (every field of every row) and `reproduce.md`.
"""

from __future__ import annotations

import json
import pathlib

import jax
import ml_collections
import numpy as np

from cplanner_jax import evaluate as evaluate_lib

METRICS = ('OR', 'CR', 'PR', 'mAR', 'failure')
# Policies whose rows do not depend on the evaluation seed.
DETERMINISTIC = ('expert', 'constant_velocity', 'plant', 'mlp_decoder')


def is_reproduce_config(config: ml_collections.ConfigDict) -> bool:
  return 'methods' in config


def evaluation_config(config: ml_collections.ConfigDict, name: str,
                      seed: int) -> ml_collections.ConfigDict:
  """The evaluator's config of method `name` at evaluation seed `seed`."""
  method = config.methods[name]
  out = ml_collections.ConfigDict(config.to_dict())
  with out.unlocked():
    del out['methods']
    del out['seeds']
    del out['skip_deterministic_seeds']
    del out['table']
  out.policy.name = method.policy
  out.policy.label = name
  out.policy.checkpoint = method.checkpoint
  out.policy.steps = method.steps
  out.policy.num_candidates = method.num_candidates
  out.seed = int(seed)
  out.output_dir = str(pathlib.Path(config.output_dir) / name /
                       f'seed_{seed}')
  return out


def _stats(values: list[float]) -> dict:
  values = np.asarray(values, np.float64)
  std = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
  return {'mean': float(np.mean(values)), 'std': std,
          'values': [float(v) for v in values]}


def aggregate(summaries: list[dict]) -> dict:
  """Mean and std over seeds of `METRICS`, over all episodes and over the
  intention-class mean."""
  return {
      group: {k: _stats([s[group][k] for s in summaries]) for k in METRICS}
      for group in ('all', 'intention_mean')
  }


def run(config: ml_collections.ConfigDict) -> dict:
  """Evaluates every method; returns (and writes) the table's content."""
  out_dir = pathlib.Path(config.output_dir)
  out_dir.mkdir(parents=True, exist_ok=True)
  seeds = [int(s) for s in config.seeds]
  if not seeds:
    raise ValueError('config.seeds is empty: expected at least one seed')
  unknown = [name for name in config.table if name not in config.methods]
  if unknown:
    raise ValueError(f'config.table names {unknown}, which are not in '
                     f'config.methods ({sorted(config.methods)})')
  rows = {}
  for name in config.table:
    method = config.methods[name]
    row = {'policy': method.policy, 'checkpoint': method.checkpoint,
           'steps': method.steps, 'num_candidates': method.num_candidates,
           'budget': method.budget, 'size': method.size}
    if (method.policy in evaluate_lib.LEARNED_KINDS and
        not pathlib.Path(method.checkpoint).exists()):
      row.update(status='not run',
                 reason=f'no checkpoint at config.methods.{name}.checkpoint='
                        f'{method.checkpoint!r}')
      print(f'reproduce: {name}: not run ({row["reason"]})')
      rows[name] = row
      continue
    run_seeds = seeds
    if config.skip_deterministic_seeds and method.policy in DETERMINISTIC:
      run_seeds = seeds[:1]
    summaries = []
    for seed in run_seeds:
      print(f'reproduce: {name}, seed {seed}')
      summaries.append(evaluate_lib.evaluate(
          evaluation_config(config, name, seed)))
    row.update(status='run', seeds=run_seeds,
               num_scenarios=summaries[0]['num_scenarios'],
               **aggregate(summaries))
    rows[name] = row
  result = {'data': config.data.path, 'max_scenarios':
            config.data.max_scenarios, 'agents': config.sim.agents,
            'seeds': seeds, 'methods': rows}
  table = format_markdown(result)
  # Every process holds the gathered summaries; one writes them.
  if jax.process_index() == 0:
    (out_dir / 'reproduce.json').write_text(json.dumps(result, indent=2))
    (out_dir / 'reproduce.md').write_text(table + '\n')
  print(table)
  return result


def _cell(stats: dict, std: bool = True) -> str:
  if not std:
    return f'{stats["mean"]:.2f}'
  return f'{stats["mean"]:.2f} ± {stats["std"]:.2f}'


def format_markdown(result: dict) -> str:
  """The paper's table shape: OR / CR / PR (mean ± std), mAR, and the
  intention-class means, one row per method."""
  head = ('| method | size | seeds | OR (%) | CR (%) | PR (%) | mAR (%) | '
          'intent. OR | intent. CR | intent. PR | budget |')
  lines = [head, '|' + '---|' * (head.count('|') - 1)]
  for name, row in result['methods'].items():
    if row['status'] != 'run':
      lines.append(f'| {name} | {row["size"]} | - | not run | | | | | | | '
                   f'{row["budget"]} |')
      continue
    a, c = row['all'], row['intention_mean']
    lines.append(
        f'| {name} | {row["size"]} | {len(row["seeds"])} | {_cell(a["OR"])} |'
        f' {_cell(a["CR"])} | {_cell(a["PR"])} | {_cell(a["mAR"], False)} | '
        f'{_cell(c["OR"], False)} | {_cell(c["CR"], False)} | '
        f'{_cell(c["PR"], False)} | {row["budget"]} |')
  return '\n'.join(lines)
