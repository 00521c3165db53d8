"""Suite generation robustness: crashes and resamples over fresh seeds.

    .venv/bin/python benchmarks/generate_robustness.py [--num 200] \
        [--seed-start 1000 | --seeds 1000,1001] [--per-seed 200] \
        [--split train] [--workers 2]

Generates `--num` scenarios in memory, exactly as the CLI does (the same
per-scenario streams, resampling and validation, then the writer's
encoding), `--per-seed` scenario indices per seed over consecutive fresh
seeds (or the given ones), and writes nothing but its results. A crash is a
scenario whose generation or encoding raised out of the generator (which
would have ended a CLI run): it is counted with its text, and the run goes
on. Reports crashes (should be 0), resampled candidates by reason, the
exceptions that were resampled (by scenario), and scenarios/s.
Prints a table and writes benchmarks/results/generate_robustness.json
(also every `--save-every` scenarios, marked incomplete, so a long run that
is stopped keeps its counts).
"""

import argparse
import multiprocessing
import os
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax.data import writer  # noqa: E402
from cplanner_jax.scenarios import generate  # noqa: E402


def _job(job):
  """One scenario as the CLI makes it; never raises (a crash is returned)."""
  family, split, seed, index = job
  try:
    scenario, info = generate._work(job)
    writer.encode_scenario(scenario)
  except Exception as e:  # pylint: disable=broad-except
    return {'seed': seed, 'index': index, 'family': family,
            'crash': generate._error_text(e)}
  return {'seed': seed, **info}


def _jobs(split, seeds, per_seed, num, config):
  schedule = generate.family_schedule(dict(config.family_weights), per_seed)
  jobs = [(schedule[i], split, seed, i) for seed in seeds
          for i in range(per_seed)]
  return jobs[:num]


def _summary(results, seconds, args, seeds, complete):
  crashes = [r for r in results if 'crash' in r]
  kept = [r for r in results if 'crash' not in r]
  reasons = {}
  for r in kept:
    for reason, n in r['rejections'].items():
      reasons[reason] = reasons.get(reason, 0) + n
  errors = [{'seed': r['seed'], 'index': r['index'], 'family': r['family'],
             **e} for r in kept for e in r['errors']]
  candidates = sum(r['attempts'] for r in kept)
  return {
      'complete': complete,
      'split': args.split, 'seeds': seeds, 'per_seed': args.per_seed,
      'workers': args.workers,
      'num_scenarios': len(results),
      'crashes': len(crashes), 'crash_details': crashes,
      'candidates': candidates,
      'resamples': candidates - len(kept),
      'resamples_by_reason': dict(sorted(reasons.items(),
                                         key=lambda kv: -kv[1])),
      'resampled_exceptions': errors,
      'seconds': seconds,
      'scenarios_per_second': len(results) / max(seconds, 1e-9),
      'cpu_count': os.cpu_count(),
  }


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--num', type=int, default=200)
  parser.add_argument('--seed-start', type=int, default=1000,
                      help='first of consecutive seeds (not --seeds)')
  parser.add_argument('--seeds', default=None,
                      help='comma-separated seeds, used in turn')
  parser.add_argument('--per-seed', type=int, default=200,
                      help='scenario indices 0..K-1 of each seed')
  parser.add_argument('--split', default='train',
                      choices=sorted(generate.SPLITS))
  parser.add_argument('--workers', type=int, default=2)
  parser.add_argument('--save-every', type=int, default=1000)
  parser.add_argument('--out',
                      default='benchmarks/results/generate_robustness.json')
  args = parser.parse_args()
  if args.num < 1 or args.per_seed < 1 or args.workers < 1:
    parser.error('--num, --per-seed and --workers must be >= 1')
  num_seeds = -(-args.num // args.per_seed)
  if args.seeds:
    seeds = [int(s) for s in args.seeds.split(',')]
    if len(seeds) < num_seeds:
      parser.error(f'--seeds gives {len(seeds)} seeds; --num {args.num} at '
                   f'--per-seed {args.per_seed} needs {num_seeds}')
    seeds = seeds[:num_seeds]
  else:
    seeds = list(range(args.seed_start, args.seed_start + num_seeds))
  config = generate.load_config()
  jobs = _jobs(args.split, seeds, args.per_seed, args.num, config)

  results = []
  t0 = time.perf_counter()
  ctx = multiprocessing.get_context('spawn')
  with ctx.Pool(args.workers, initializer=generate._init_worker,
                initargs=(config.to_dict(),)) as pool:
    for r in pool.imap(_job, jobs, chunksize=4):
      results.append(r)
      if 'crash' in r:
        print(f'CRASH seed {r["seed"]} index {r["index"]}: {r["crash"]}',
              file=sys.stderr)
      if len(results) % args.save_every == 0 and len(results) < len(jobs):
        partial = _summary(results, time.perf_counter() - t0, args, seeds,
                           complete=False)
        print(f'{len(results)}/{len(jobs)} scenarios, '
              f'{partial["crashes"]} crashes, {partial["resamples"]} '
              f'resamples ({partial["scenarios_per_second"]:.2f}/s)',
              file=sys.stderr)
        write_results(args.out, partial)
  result = _summary(results, time.perf_counter() - t0, args, seeds,
                    complete=True)

  print(f'| split | seeds | scenarios | crashes | candidates | resamples | '
        f'seconds | scenarios/s |')
  print('|---|---|---|---|---|---|---|---|')
  print(f'| {args.split} | {seeds[0]}-{seeds[-1]} | {result["num_scenarios"]} '
        f'| {result["crashes"]} | {result["candidates"]} | '
        f'{result["resamples"]} | {result["seconds"]:.1f} | '
        f'{result["scenarios_per_second"]:.2f} |')
  print()
  print('| resample reason | candidates |')
  print('|---|---|')
  for reason, n in result['resamples_by_reason'].items():
    print(f'| {reason} | {n} |')
  if result['resampled_exceptions']:
    print()
    print('| seed | index | family | attempt | stage | exception |')
    print('|---|---|---|---|---|---|')
    for e in result['resampled_exceptions']:
      print(f'| {e["seed"]} | {e["index"]} | {e["family"]} | {e["attempt"]} '
            f'| {e["stage"]} | {e["error"][:80]} |')
  write_results(args.out, result)


if __name__ == '__main__':
  main()
