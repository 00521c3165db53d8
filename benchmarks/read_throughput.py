"""Scenarios per second of both WOMD readers, on one CPU core.

  python benchmarks/read_throughput.py [--num-synthetic 300] [--out PATH]

Measures `read_scenarios` end to end (file read, CRC checks, protobuf parse,
conversion to padded NumPy pytrees, default `PaddingConfig`) on
  * the real records in ../shared/data/womd/ (if present), each read
    repeatedly, and
  * `--num-synthetic` random valid scenarios (`data.testing`) written once
    per record format, then streamed.
The process is pinned to one core and NumPy to one thread. Prints a table
and writes JSON to benchmarks/results/read_throughput.json (or `--out`).
"""

from __future__ import annotations

import os

os.environ.setdefault('OMP_NUM_THREADS', '1')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('MKL_NUM_THREADS', '1')

import argparse  # pylint: disable=g-import-not-at-top,wrong-import-position
import pathlib
import platform
import tempfile
import sys
import time

from cplanner_jax.data import datatypes
from cplanner_jax.data import reader
from cplanner_jax.data import testing
from cplanner_jax.data import writer

_ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(_ROOT))

from benchmarks._results import write_results  # noqa: E402

WOMD_DIR = _ROOT.parent / 'shared' / 'data' / 'womd'
REAL_FILES = {
    'motion_data_one_example.tfrecord': 'example',
    'motion_data_one_scenario.tfrecord': 'scenario',
    'womd_scenario_input.tfrecord': 'scenario',
}


def _pin_one_core() -> str:
  if hasattr(os, 'sched_setaffinity'):
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return f'pinned to core {core}'
  return 'not pinned (no sched_setaffinity)'


def _time_reads(spec, padding, min_seconds: float = 0.0
                ) -> tuple[int, float, float]:
  """Reads `spec` whole, repeatedly for at least `min_seconds`.

  Returns (scenarios, wall seconds, CPU seconds of this process). On a
  shared machine the CPU-time rate is the one-free-core figure; the wall
  rate includes time the core was lent to other processes.
  """
  count, start, cpu_start = 0, time.perf_counter(), time.process_time()
  while True:
    for _ in reader.read_scenarios(spec, padding=padding):
      count += 1
    elapsed = time.perf_counter() - start
    if elapsed >= min_seconds:
      return count, elapsed, time.process_time() - cpu_start


def _row(data, kind, count, wall, cpu, path, **extra):
  return dict(data=data, format=kind, scenarios=count, wall_seconds=wall,
              cpu_seconds=cpu, scenarios_per_s=count / wall,
              scenarios_per_cpu_s=count / cpu,
              mb=path.stat().st_size / 1e6, **extra)


def main(argv=None) -> dict:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument('--num-synthetic', type=int, default=300)
  parser.add_argument('--min-seconds', type=float, default=3.0,
                      help='time spent per real record')
  parser.add_argument('--out', default=str(
      _ROOT / 'benchmarks' / 'results' / 'read_throughput.json'))
  args = parser.parse_args(argv)
  pinning = _pin_one_core()
  padding = datatypes.PaddingConfig()
  rows = []

  for name, kind in REAL_FILES.items():
    path = WOMD_DIR / name
    if not path.exists():
      print(f'skipping {name}: {WOMD_DIR} is absent')
      continue
    next(reader.read_scenarios(path, padding=padding))  # warm caches
    count, wall, cpu = _time_reads(path, padding, args.min_seconds)
    rows.append(_row(f'real {name}', kind, count, wall, cpu, path))

  start = time.perf_counter()
  synthetic = [testing.random_scenario(seed, padding)
               for seed in range(args.num_synthetic)]
  generate_s = time.perf_counter() - start
  with tempfile.TemporaryDirectory() as tmp:
    for kind in writer.WRITE_FORMATS:
      path = pathlib.Path(tmp) / f'synthetic.{kind}.tfrecord'
      start = time.perf_counter()
      writer.write_scenarios(path, synthetic, record_format=kind)
      write_s = time.perf_counter() - start
      count, wall, cpu = _time_reads(path, padding)
      rows.append(_row(f'synthetic x{args.num_synthetic}', kind, count, wall,
                       cpu, path, write_scenarios_per_s=count / write_s))

  print(f'\nread throughput, default padding {padding}, {pinning}, '
        f'{platform.processor() or platform.machine()}')
  print(f"{'data':<44} {'format':<9} {'n':>5} {'MB/rec':>7} {'read/s':>8} "
        f"{'read/cpu-s':>10} {'write/s':>8}")
  for row in rows:
    write = row.get('write_scenarios_per_s')
    records = row['scenarios'] if 'synthetic' in row['data'] else 1
    print(f"{row['data']:<44} {row['format']:<9} {row['scenarios']:>5} "
          f"{row['mb'] / records:>7.2f} "
          f"{row['scenarios_per_s']:>8.1f} {row['scenarios_per_cpu_s']:>10.1f} "
          f"{'' if write is None else f'{write:.1f}':>8}")
  result = dict(benchmark='read_throughput', padding=str(padding),
                pinning=pinning, generate_seconds=generate_s, rows=rows)
  write_results(args.out, result)
  return result


if __name__ == '__main__':
  main()
