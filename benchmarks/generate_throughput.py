"""Scenario-suite generation throughput (scenarios/s), validation included.

    .venv/bin/python benchmarks/generate_throughput.py [--num 60] [--workers 2]

Measures the steady state: the worker pool is started and every worker has
compiled the validation metrics before the clock starts (a warm-up batch),
then `--num` scenarios are generated in order (as the CLI does), plus the
same with the writer's encoding. Also reports the single-process time split
(scene build + traffic rollout / assembly / validation / encoding).
Prints a table and writes benchmarks/results/generate_throughput.json.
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
from cplanner_jax.scenarios import assemble, families, generate, validate  # noqa: E402


def _warm(_):
  config = generate._WORKER['config']
  for fam in ('cruise', 'unprotected_left'):
    generate.generate_one(fam, 'train', 12345, 0, config)
  return os.getpid()


def _job(job):
  scenario, info = generate._work(job)
  return len(writer.encode_scenario(scenario)), info['attempts']


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--num', type=int, default=60)
  parser.add_argument('--workers', type=int, default=2)
  parser.add_argument('--out', default='benchmarks/results/generate_throughput.json')
  args = parser.parse_args()
  config = generate.load_config()
  schedule = generate.family_schedule(dict(config.family_weights), args.num)
  jobs = [(schedule[i], 'validation', 7, i) for i in range(args.num)]

  # Single-process breakdown.
  generate._init_worker(config.to_dict())
  _warm(None)
  parts = {'build+rollout': 0.0, 'assemble': 0.0, 'validate': 0.0,
           'encode': 0.0}
  n_single = min(16, args.num)
  for fam, split, seed, i in jobs[:n_single]:
    rng, _ = generate.scenario_rngs(config.version, split, seed, i, 0)
    t0 = time.perf_counter()
    scene = families.build(fam, rng, families.MODES[fam][0])
    out = assemble.rollout_scene(scene)
    t1 = time.perf_counter()
    sc = assemble.to_scenario(scene, out, 'bench', rng)
    t2 = time.perf_counter()
    validate.score(sc)
    t3 = time.perf_counter()
    writer.encode_scenario(sc)
    t4 = time.perf_counter()
    parts['build+rollout'] += t1 - t0
    parts['assemble'] += t2 - t1
    parts['validate'] += t3 - t2
    parts['encode'] += t4 - t3
  parts = {k: 1000 * v / n_single for k, v in parts.items()}

  ctx = multiprocessing.get_context('spawn')
  with ctx.Pool(args.workers, initializer=generate._init_worker,
                initargs=(config.to_dict(),)) as pool:
    pool.map(_warm, range(args.workers), chunksize=1)
    t0 = time.perf_counter()
    results = list(pool.imap(_job, jobs, chunksize=4))
    seconds = time.perf_counter() - t0
  attempts = sum(a for _, a in results)
  rate = args.num / seconds
  result = {
      'num_scenarios': args.num, 'workers': args.workers,
      'seconds': seconds, 'scenarios_per_second': rate,
      'candidates_per_second': attempts / seconds,
      'mean_attempts': attempts / args.num,
      'single_process_ms_per_candidate': parts,
      'cpu_count': os.cpu_count(),
      'note': 'shared 2-core machine, other jobs running',
  }
  print('| workers | scenarios | seconds | scenarios/s | candidates/s |')
  print('|---|---|---|---|---|')
  print(f'| {args.workers} | {args.num} | {seconds:.1f} | {rate:.2f} | '
        f'{attempts / seconds:.2f} |')
  print()
  print('| stage (1 process) | ms per candidate |')
  print('|---|---|')
  for k, v in parts.items():
    print(f'| {k} | {v:.1f} |')
  write_results(args.out, result)


if __name__ == '__main__':
  main()
