"""The reproduction table: every method of `configs/reproduce.py`, 3 seeds.

    python -m cplanner_jax.evaluate --config configs/reproduce.py

For each method and evaluation seed it runs `evaluator.evaluate` (outputs in
`output_dir/<method>/seed_<s>/`, resumed where rows are already written),
then reports OR / CR / PR as mean ± std over the seeds (sample std, ddof 1),
mAR, and the same over the mean of the intention classes. A learned method
whose checkpoint is absent is listed as not run. A deterministic method
(`methods.py`: expert, constant velocity, the regression heads; a
method's `policy` is a name of that registry) gives the same rows for
every seed, so with `skip_deterministic_seeds` it is evaluated once and its
std is 0 by construction.

A learned method may name several training runs: `training_seeds` and a
`checkpoint` holding `{training_seed}` (e.g. `runs/cpu_consistency_seed{training_seed}`).
Each run is evaluated at every evaluation seed; the row's mean ± std is
then over the training runs (each run's mean over the evaluation seeds), so
the spread says how much the recipe, not the noise draw, moves a result.
Where a difference between two methods is within twice their larger std,
the table calls it a tie rather than naming a best method.

A method with `results` (the `reproduce.json` files of earlier runs of
this table, e.g. ones whose training runs another session or machine made)
is read from those files instead of evaluated, with each run's command,
commit and machine kept on its row; the data, agents, evaluation seeds,
sampler and acceleration limit must match (`read_row`), and several files
join their training seeds into one row (`read_rows`). So a table whose runs
do not fit in one sitting is still one command.

Writes `reproduce.json` (every field of every row, and what produced it),
`reproduce.md`, and
`reproduction.json` (the committed schema of `docs/results/`: per row the
method, its size and its per-training-seed OR / CR / PR, with the command,
the commit and the machine that produced it).
"""

from __future__ import annotations

import json
import os
import pathlib
import platform
import shlex
import subprocess
import sys
from typing import Callable

import jax
import ml_collections
import numpy as np

from cplanner_jax import methods
from cplanner_jax.evaluation import evaluator

METRICS = ('OR', 'CR', 'PR', 'mAR', 'failure')


def is_reproduce_config(config: ml_collections.ConfigDict) -> bool:
  return 'methods' in config


def evaluation_config(config: ml_collections.ConfigDict, name: str,
                      seed: int, training_seed: int | None = None,
                      checkpoint: str | None = None
                      ) -> ml_collections.ConfigDict:
  """The evaluator's config of method `name` at evaluation seed `seed`
  (of the training run `training_seed`, whose workdir is `checkpoint`)."""
  method = config.methods[name]
  out = ml_collections.ConfigDict(config.to_dict())
  with out.unlocked():
    del out['methods']
    del out['seeds']
    del out['skip_deterministic_seeds']
    del out['table']
  method_dir = pathlib.Path(config.output_dir) / name
  if training_seed is not None:
    method_dir = method_dir / f'training_seed_{training_seed}'
  out.policy.name = methods.canonical_name(
      method.policy, f'config.methods.{name}.policy')
  out.policy.label = name
  out.policy.checkpoint = (method.checkpoint if checkpoint is None
                           else checkpoint)
  out.policy.steps = method.steps
  out.policy.num_candidates = method.num_candidates
  out.seed = int(seed)
  out.output_dir = str(method_dir / f'seed_{seed}')
  return out


def _stats(values: list[float]) -> dict:
  values = np.asarray(values, np.float64)
  std = float(np.std(values, ddof=1)) if len(values) > 1 else 0.0
  return {'mean': float(np.mean(values)), 'std': std,
          'values': [float(v) for v in values]}


def training_runs(method: ml_collections.ConfigDict) -> list[tuple]:
  """`(training_seed or None, checkpoint)` of each training run of a method.

  A method without `training_seeds` is one run at `method.checkpoint`.
  """
  seeds = tuple(method.get('training_seeds', ()) or ())
  if not seeds:
    return [(None, method.checkpoint)]
  if '{training_seed}' not in method.checkpoint:
    raise ValueError(
        f'checkpoint={method.checkpoint!r} names training_seeds={seeds} but '
        "has no '{training_seed}' to put them in")
  return [(int(s), method.checkpoint.format(training_seed=s)) for s in seeds]


def aggregate(summaries: list[dict]) -> dict:
  """Mean and std over seeds of `METRICS`, over all episodes and over the
  intention-class mean."""
  return {
      group: {k: _stats([s[group][k] for s in summaries]) for k in METRICS}
      for group in ('all', 'intention_mean')
  }


def run(config: ml_collections.ConfigDict,
        evaluate: Callable[[ml_collections.ConfigDict], dict] = (
            evaluator.evaluate)) -> dict:
  """Evaluates every method; returns (and writes) the table's content.

  `evaluate(evaluation config) -> summary` runs one method at one seed
  (the evaluator; tests give known summaries instead).
  """
  out_dir = pathlib.Path(config.output_dir)
  out_dir.mkdir(parents=True, exist_ok=True)
  seeds = [int(s) for s in config.seeds]
  if not seeds:
    raise ValueError('config.seeds is empty: expected at least one seed')
  unknown = [name for name in config.table if name not in config.methods]
  if unknown:
    raise ValueError(f'config.table names {unknown}, which are not in '
                     f'config.methods ({sorted(config.methods)})')
  policies = {name: methods.get(config.methods[name].policy,
                                f'config.methods.{name}.policy')
              for name in config.table}
  rows = {}
  for name in config.table:
    method = config.methods[name]
    if method.get('results'):
      rows[name] = read_rows(tuple(method.results), name, config,
                             policies[name])
      print(f'reproduce: {name}: read from {", ".join(method.results)}')
      continue
    row = {'policy': policies[name].name, 'checkpoint': method.checkpoint,
           'steps': method.steps, 'num_candidates': method.num_candidates,
           'budget': method.budget, 'size': method.size}
    if policies[name].learned:
      row['max_accel'] = float(config.policy.max_accel)
    runs = training_runs(method)
    missing = [path for _, path in runs
               if policies[name].learned and not pathlib.Path(path).exists()]
    if missing:
      row.update(status='not run',
                 reason=f'no checkpoint at config.methods.{name}.checkpoint='
                        f'{missing[0]!r}')
      print(f'reproduce: {name}: not run ({row["reason"]})')
      rows[name] = row
      continue
    run_seeds = seeds
    if config.skip_deterministic_seeds and policies[name].deterministic:
      run_seeds = seeds[:1]
    per_run = []
    for training_seed, checkpoint in runs:
      summaries = []
      for seed in run_seeds:
        label = '' if training_seed is None else (
            f', training seed {training_seed}')
        print(f'reproduce: {name}{label}, seed {seed}')
        summaries.append(evaluate(evaluation_config(
            config, name, seed, training_seed, checkpoint)))
      per_run.append((training_seed, checkpoint, summaries))
    row.update(status='run', seeds=run_seeds,
               num_scenarios=per_run[0][2][0]['num_scenarios'])
    if runs[0][0] is None:
      row.update(aggregate(per_run[0][2]))
    else:
      row['per_training_seed'] = [
          {'seed': training_seed, 'checkpoint': checkpoint,
           **aggregate(summaries)}
          for training_seed, checkpoint, summaries in per_run]
      row.update(aggregate_training_runs(row['per_training_seed']))
    rows[name] = row
  result = {**table_scope(config), 'methods': rows,
            'provenance': provenance()}
  table = format_markdown(result)
  # Every process holds the gathered summaries; one writes them.
  if jax.process_index() == 0:
    (out_dir / 'reproduce.json').write_text(json.dumps(result, indent=2))
    (out_dir / 'reproduce.md').write_text(table + '\n')
    (out_dir / 'reproduction.json').write_text(
        json.dumps(committed_schema(result), indent=2) + '\n')
  print(table)
  return result


def table_scope(config: ml_collections.ConfigDict) -> dict:
  """What every row of one table shares: the data, the agents and the
  evaluation seeds (a row read from an earlier run must match them)."""
  return {'data': config.data.path,
          'max_scenarios': config.data.max_scenarios,
          'agents': config.sim.agents,
          'seeds': [int(s) for s in config.seeds]}


def read_row(path: str, name: str, config: ml_collections.ConfigDict,
             policy: methods.Method) -> dict:
  """Row `name` of the `reproduce.json` at `path`, written by an earlier run
  of this table (another session or machine trained and evaluated it), with
  `provenance`: a list of the file and that run's command, commit and
  machine.

  Raises:
    FileNotFoundError, ValueError: naming `path` and the field, when the
      file is missing or not a table, holds no row `name` that was run, or
      was evaluated on other data, agents or seeds, or with another
      policy, sampler or acceleration limit than this config's.
  """
  field = f'config.methods.{name}.results'
  try:
    earlier = json.loads(pathlib.Path(path).read_text())
  except FileNotFoundError:
    raise FileNotFoundError(f'{field}={path!r}: no such file') from None
  except json.JSONDecodeError as e:
    raise ValueError(f'{field}={path!r}: not JSON ({e})') from None
  if not isinstance(earlier, dict) or 'methods' not in earlier:
    raise ValueError(f"{field}={path!r}: not a reproduce.json (no 'methods')")
  row = earlier['methods'].get(name)
  if row is None or row.get('status') != 'run':
    raise ValueError(f'{field}={path!r}: holds no evaluated row {name!r} '
                     f'(rows: {sorted(earlier["methods"])})')
  for key, value in table_scope(config).items():
    if earlier.get(key) != value:
      raise ValueError(f'{field}={path!r}: {key} is {earlier.get(key)!r} '
                       f'there and {value!r} in this config')
  method = config.methods[name]
  expected = {'policy': policy.name, 'steps': method.steps,
              'num_candidates': method.num_candidates}
  if policy.learned:
    expected['max_accel'] = float(config.policy.max_accel)
  for key, value in expected.items():
    if row.get(key) != value:
      raise ValueError(f'{field}={path!r}: row {name!r} has {key}='
                       f'{row.get(key)!r}, this config {value!r}')
  # A row that an earlier run itself read keeps its own sources.
  sources = row.get('provenance') or [
      {'file': str(path), **(earlier.get('provenance') or {})}]
  return {**row, 'provenance': sources}


def read_rows(paths: tuple[str, ...], name: str,
              config: ml_collections.ConfigDict,
              policy: methods.Method) -> dict:
  """Row `name` from the `reproduce.json` files at `paths` (`read_row`
  each): one file's row as it is, or, from several, the training runs of
  all of them in one row, its mean ± std over them recomputed (e.g. each
  training seed trained and evaluated in another sitting).

  Raises:
    ValueError: besides `read_row`'s, naming the field, when no path is
      given, or several files are not rows of distinct training seeds.
  """
  field = f'config.methods.{name}.results'
  if not paths:
    raise ValueError(f'{field} is empty')
  parts = [read_row(path, name, config, policy) for path in paths]
  if len(parts) == 1:
    return parts[0]
  runs = []
  for path, part in zip(paths, parts):
    if 'per_training_seed' not in part:
      raise ValueError(f'{field}: {path!r} holds one run without a training '
                       'seed; several files join only rows of training seeds')
    runs += part['per_training_seed']
  seeds = [run['seed'] for run in runs]
  if len(set(seeds)) != len(seeds):
    raise ValueError(f'{field}: the files repeat a training seed ({seeds})')
  order = np.argsort(seeds, kind='stable')
  runs = [runs[i] for i in order]
  return {**parts[0], 'checkpoint': [part['checkpoint'] for part in parts],
          'per_training_seed': runs, **aggregate_training_runs(runs),
          'provenance': [source for part in parts
                         for source in part['provenance']]}


def aggregate_training_runs(runs: list[dict]) -> dict:
  """Mean and std over training runs of each run's mean over evaluation
  seeds; `eval_std` is the runs' mean std over evaluation seeds."""
  out = {}
  for group in ('all', 'intention_mean'):
    out[group] = {}
    for k in METRICS:
      stats = _stats([run[group][k]['mean'] for run in runs])
      stats['eval_std'] = float(np.mean([run[group][k]['std']
                                         for run in runs]))
      out[group][k] = stats
  return out


# Lower is better for these; higher for the rest.
_LOWER_IS_BETTER = ('OR', 'CR', 'failure')


def verdicts(result: dict, metrics=('OR', 'CR', 'PR')) -> dict:
  """Per metric, the best learned method where it beats every other by more
  than twice the larger of the two stds, else the tie of the methods within
  that margin of the best; 'behind' lists the others. Only rows of two or
  more training runs are candidates: one run has no training-seed spread to
  compare against (reference policies have none either)."""
  rows = {name: row for name, row in result['methods'].items()
          if row['status'] == 'run' and row['size'] != 'reference' and
          len(row.get('per_training_seed', ())) >= 2}
  out = {}
  for k in metrics:
    if len(rows) < 2:  # nothing to compare with
      break
    sign = 1.0 if k in _LOWER_IS_BETTER else -1.0
    best = min(rows, key=lambda n: sign * rows[n]['all'][k]['mean'])
    b = rows[best]['all'][k]
    tied = [n for n in rows if n != best and
            sign * (rows[n]['all'][k]['mean'] - b['mean']) <=
            2 * max(b['std'], rows[n]['all'][k]['std'])]
    out[k] = ({'best': best} if not tied else
              {'tie': sorted([best] + tied)})
    # The rest are beyond that margin of the best.
    out[k]['behind'] = sorted(n for n in rows if n != best and n not in tied)
  return out


def provenance() -> dict:
  """What produced a table: the command, the commit and the machine."""
  try:
    commit = subprocess.run(['git', 'rev-parse', 'HEAD'], capture_output=True,
                            text=True, check=True,
                            cwd=pathlib.Path(__file__).parent).stdout.strip()
  except (OSError, subprocess.CalledProcessError):
    commit = 'unknown (not a git checkout)'
  devices = jax.devices()
  # Quoted as a shell would need it, so the command can be pasted back.
  return {'command': 'python -m cplanner_jax.evaluate ' + shlex.join(
              sys.argv[1:]),
          'commit': commit,
          'machine': f'{platform.machine()}, {os.cpu_count()} CPU cores, '
                     f'{len(devices)} x {devices[0].device_kind} '
                     f'({devices[0].platform}), jax {jax.__version__}'}


def committed_schema(result: dict) -> dict:
  """The table in the schema committed under `docs/results/`."""
  rows = []
  for name, row in result['methods'].items():
    entry = {'method': name, 'size': row['size'], 'policy': row['policy'],
             'budget': row['budget'], 'status': row['status']}
    if row['status'] == 'run':
      runs = row.get('per_training_seed') or [
          {'seed': None, **{g: row[g] for g in ('all', 'intention_mean')}}]
      entry['per_training_seed'] = [
          {'seed': run['seed'],
           **{k: run['all'][k]['mean'] for k in ('OR', 'CR', 'PR', 'mAR')},
           'eval_std': {k: run['all'][k]['std'] for k in ('OR', 'CR', 'PR')}}
          for run in runs]
      entry.update({k: {'mean': row['all'][k]['mean'],
                        'std': row['all'][k]['std']}
                    for k in ('OR', 'CR', 'PR', 'mAR')})
    if 'provenance' in row:  # read from an earlier run (`read_row`)
      entry['provenance'] = row['provenance']
    rows.append(entry)
  return {'rows': rows, 'verdicts': verdicts(result),
          'data': result['data'], 'max_scenarios': result['max_scenarios'],
          'agents': result['agents'], 'evaluation_seeds': result['seeds'],
          'units': 'percent', **provenance()}


def _cell(stats: dict, std: bool = True) -> str:
  if not std:
    return f'{stats["mean"]:.2f}'
  return f'{stats["mean"]:.2f} ± {stats["std"]:.2f}'


def format_markdown(result: dict) -> str:
  """The paper's table shape: OR / CR / PR (mean ± std), mAR, and the
  intention-class means, one row per method."""
  head = ('| method | size | training seeds | OR (%) | CR (%) | PR (%) | '
          'mAR (%) | intent. OR | intent. CR | intent. PR | budget |')
  lines = [head, '|' + '---|' * (head.count('|') - 1)]
  for name, row in result['methods'].items():
    if row['status'] != 'run':
      lines.append(f'| {name} | {row["size"]} | - | not run | | | | | | | '
                   f'{row["budget"]} |')
      continue
    a, c = row['all'], row['intention_mean']
    lines.append(
        f'| {name} | {row["size"]} | {_training_seeds(row)} | '
        f'{_cell(a["OR"])} |'
        f' {_cell(a["CR"])} | {_cell(a["PR"])} | {_cell(a["mAR"], False)} | '
        f'{_cell(c["OR"], False)} | {_cell(c["CR"], False)} | '
        f'{_cell(c["PR"], False)} | {row["budget"]} |')
  lines.append('')
  for k, verdict in verdicts(result).items():
    behind = (f'; behind by more than twice the std: '
              f'{", ".join(verdict["behind"])}' if verdict['behind'] else '')
    lines.append(f'- {k}: ' + (f'best: {verdict["best"]}' if 'best' in verdict
                               else 'tie for best: ' +
                               ', '.join(verdict['tie'])) + behind)
  per_seed = [(name, run) for name, row in result['methods'].items()
              for run in row.get('per_training_seed', ())]
  if per_seed:
    lines += ['', '| method | training seed | OR (%) | CR (%) | PR (%) |',
              '|---|---|---|---|---|']
    lines += [f'| {name} | {run["seed"]} | {_cell(run["all"]["OR"])} | '
              f'{_cell(run["all"]["CR"])} | {_cell(run["all"]["PR"])} |'
              for name, run in per_seed]
  return '\n'.join(lines)


def _training_seeds(row: dict) -> str:
  runs = row.get('per_training_seed')
  return ', '.join(str(r['seed']) for r in runs) if runs else '1 run'
