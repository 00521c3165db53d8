"""Train-step throughput of every training config, against the matmul rate.

    .venv/bin/python benchmarks/train_throughput.py [--steps 10]
        [--configs demo,mlp_decoder,plant,diffusion_planner,consistency_planner]
        [--batch 8]

Per config it jits the trainer's own step (in-graph sampling and
tokenization, the loss, its gradient, Adam, the EMA) on a batch of
generated scenarios, and reports samples/s (the median step over `--steps`
after warm-up), the FLOPs per sample from XLA's cost analysis of that
compiled step, and the step's FLOP rate as a fraction of a float32 1024^3
matmul rate measured in the same run. `--batch` overrides the configs'
scenarios per step (the paper configs' 256 do not fit a CPU run); FLOPs
per sample do not depend on it. Writes
benchmarks/results/train_throughput.json.
"""

from __future__ import annotations

import argparse
import pathlib
import sys
import time

import jax
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import write_results  # noqa: E402

from benchmarks.planner_latency import matmul_rate  # noqa: E402

from cplanner_jax import config_files  # noqa: E402
from cplanner_jax.models.summary import compiled_flops  # noqa: E402
from cplanner_jax.scenarios import generate  # noqa: E402
from cplanner_jax.train import dataset as dataset_lib  # noqa: E402
from cplanner_jax.train import trainer as trainer_lib  # noqa: E402

CONFIGS = ('demo', 'mlp_decoder', 'plant', 'diffusion_planner',
           'consistency_planner')


def _scenarios(count: int, tokenizer):
  suite = generate.load_config()
  families = generate.family_schedule(dict(suite.family_weights), count)
  examples = []
  for index, family in enumerate(families):
    scenario, _ = generate.generate_one(family, 'validation', 0, index, suite)
    examples.append(dataset_lib.training_scenario(scenario, tokenizer))
  return jax.tree.map(lambda *a: np.stack(a), *examples)


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--steps', type=int, default=10)
  parser.add_argument('--configs', default=','.join(CONFIGS))
  parser.add_argument('--batch', type=int, default=8,
                      help='scenarios per step (overrides the config)')
  parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                           'train_throughput.json'))
  args = parser.parse_args()
  rate = matmul_rate()
  print(f'matmul rate: {rate / 1e9:.1f} GFLOP/s (float32, 1024^3)',
        flush=True)
  pool = None
  rows = []
  for name in args.configs.split(','):
    config = config_files.load(name)
    config.batch_size = args.batch
    run = trainer_lib.Trainer(config, '/tmp/cplanner_train_throughput')
    if pool is None:
      pool = _scenarios(args.batch, run.tokenizer)
    state = trainer_lib.sharding.replicate(run.init_state(), run.mesh)
    batch = run.global_batch(pool)
    flops = compiled_flops(run.step_fn, state, batch, None)
    state, metrics = run.step_fn(state, batch, None)  # compile, warm up
    jax.block_until_ready(metrics)
    times = []
    for _ in range(args.steps):
      start = time.perf_counter()
      state, metrics = run.step_fn(state, batch, None)
      jax.block_until_ready(metrics)
      times.append(time.perf_counter() - start)
    step_s = float(np.median(times))
    samples = config.batch_size * config.data.frames_per_scenario
    row = {'config': name, 'kind': config.planner.kind,
           'size': config.planner.size, 'scenarios_per_step': args.batch,
           'samples_per_step': samples, 'step_ms': 1e3 * step_s,
           'samples_per_s': samples / step_s,
           'flops_per_sample': flops / samples,
           'flop_rate_fraction': flops / step_s / rate}
    rows.append(row)
    print(f'{name}: {row["samples_per_s"]:.1f} samples/s, '
          f'{row["flops_per_sample"] / 1e6:.0f} MFLOP/sample, '
          f'{100 * row["flop_rate_fraction"]:.1f} % of the matmul rate',
          flush=True)
  print()
  print('| config | kind | size | samples/step | step ms | samples/s | '
        'MFLOP/sample | % of matmul rate |')
  print('|---|---|---|---|---|---|---|---|')
  for r in rows:
    print(f'| {r["config"]} | {r["kind"]} | {r["size"]} | '
          f'{r["samples_per_step"]} | {r["step_ms"]:.0f} | '
          f'{r["samples_per_s"]:.1f} | {r["flops_per_sample"] / 1e6:.0f} | '
          f'{100 * r["flop_rate_fraction"]:.1f} |')
  write_results(args.out, {
      'matmul_flops_per_s': rate, 'devices': jax.device_count(),
      'device': str(jax.devices()[0]), 'rows': rows})


if __name__ == '__main__':
  main()
