"""A trained planner against issue 22's goals for the demo checkpoint: a
fresh generated split of another seed, and the real WOMD scenes.

    .venv/bin/python benchmarks/checkpoint_goals.py [--checkpoint checkpoints/demo]
        [--policy consistency] [--fresh-seed 300] [--fresh-scenarios 200]
        [--real-dir ../shared/data/womd] [--seeds 0,1,2]

The fresh split is `--fresh-scenarios` generated validation scenarios of
generator seed `--fresh-seed` (neither the selection seed nor a reported
one), generated into data_cache/suite/fresh_<seed> when absent with the
command it prints. The real scenes are every `*.tfrecord` in `--real-dir`
(skipped when the folder is absent; WOMD's licence keeps them out of the
repository). Each is evaluated under the protocol (IDM agents, 80 steps,
`configs/evaluate.py`) at evaluation seeds `--seeds`; the table gives OR,
CR, PR (mean ± std over the seeds, %), the failed episodes per seed, and
whether the goals hold: fresh split OR <= 2, CR <= 4, PR >= 95; real
scenes no failed episode and PR >= 90. Writes
benchmarks/results/checkpoint_goals.json.
"""

from __future__ import annotations

import argparse
import pathlib
import subprocess
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax.configs import evaluate as evaluate_config  # noqa: E402
from cplanner_jax.configs import training  # noqa: E402
from cplanner_jax.evaluation import evaluator  # noqa: E402

FRESH_GOALS = {'OR': ('<=', 2.0), 'CR': ('<=', 4.0), 'PR': ('>=', 95.0)}


def _fresh_split(seed: int, num: int) -> str:
  if seed in (0, training.SELECTION_SEED):
    raise SystemExit(f'--fresh-seed={seed}: that generator seed is the '
                     'selection split or a reported one; pick another')
  out = ROOT / 'data_cache' / 'suite' / f'fresh_{seed}'
  spec = str(out / 'validation.tfrecord*')
  if not list(out.glob('validation.tfrecord*')):
    command = [sys.executable, '-m', 'cplanner_jax.scenarios.generate',
               '--split', 'validation', '--num-scenarios', str(num),
               '--seed', str(seed), '--out', str(out), '--workers', '2']
    print('generating the fresh split:', ' '.join(command[1:]))
    subprocess.run(command, check=True, cwd=ROOT)
  return spec


def _evaluate(path: str, args, seed: int, name: str, max_scenarios: int):
  config = evaluate_config.get_config()
  config.data.path = path
  config.data.max_scenarios = max_scenarios
  config.policy.name = args.policy
  config.policy.checkpoint = args.checkpoint
  config.seed = seed
  config.progress_bar = False
  config.output_dir = str(ROOT / 'out' / 'checkpoint_goals' / name /
                          f'seed_{seed}')
  summary = evaluator.evaluate(config)['all']
  return {k: float(summary[k]) for k in ('OR', 'CR', 'PR', 'failure')} | {
      'episodes': int(summary['count'])}


def _holds(value: float, goal) -> bool:
  op, bound = goal
  return value <= bound if op == '<=' else value >= bound


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
  parser.add_argument('--checkpoint', default='checkpoints/demo')
  parser.add_argument('--policy', default='consistency')
  parser.add_argument('--fresh-seed', type=int, default=300)
  parser.add_argument('--fresh-scenarios', type=int, default=200)
  parser.add_argument('--real-dir', default=str(ROOT.parent / 'shared' /
                                                'data' / 'womd'))
  parser.add_argument('--seeds', default='0,1,2')
  parser.add_argument('--out',
                      default='benchmarks/results/checkpoint_goals.json')
  args = parser.parse_args(argv)
  seeds = [int(s) for s in args.seeds.split(',')]

  splits = [('fresh', _fresh_split(args.fresh_seed, args.fresh_scenarios),
             args.fresh_scenarios)]
  real = pathlib.Path(args.real_dir)
  if sorted(real.glob('*.tfrecord')):
    splits.append(('real', str(real / '*.tfrecord'), -1))
  else:
    print(f'{real}: no *.tfrecord; the real scenes are skipped')

  results = []
  for name, path, limit in splits:
    per_seed = [_evaluate(path, args, s, name, limit) for s in seeds]
    row = {'split': name, 'path': path, 'per_seed': per_seed}
    for k in ('OR', 'CR', 'PR', 'failure'):
      values = [r[k] for r in per_seed]
      row[k] = {'mean': float(np.mean(values)), 'std': float(np.std(values))}
    if name == 'fresh':
      row['goals'] = {k: _holds(row[k]['mean'], g)
                      for k, g in FRESH_GOALS.items()}
    else:
      row['goals'] = {'no failure': all(r['failure'] == 0 for r in per_seed),
                      'PR': _holds(row['PR']['mean'], ('>=', 90.0))}
    results.append(row)

  print(f'\n{args.policy} from {args.checkpoint}, evaluation seeds {seeds}')
  print('| split | OR | CR | PR | failed % per seed | goals held |')
  print('|---|---|---|---|---|---|')
  for row in results:
    cell = lambda k: f"{row[k]['mean']:.2f} ± {row[k]['std']:.2f}"
    failed = ' / '.join(f"{r['failure']:.1f}" for r in row['per_seed'])
    goals = ', '.join(f'{k} {"yes" if v else "no"}'
                      for k, v in row['goals'].items())
    print(f"| {row['split']} | {cell('OR')} | {cell('CR')} | {cell('PR')} "
          f'| {failed} | {goals} |')
  write_results(args.out, {'checkpoint': args.checkpoint,
                           'policy': args.policy, 'seeds': seeds,
                           'fresh_seed': args.fresh_seed,
                           'splits': results})


if __name__ == '__main__':
  main()
