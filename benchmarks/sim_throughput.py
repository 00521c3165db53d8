"""Closed-loop simulator throughput: scenario-steps/s and agent-steps/s.

    .venv/bin/python benchmarks/sim_throughput.py [--out FILE] [--quick]

Full 80-step rollouts of the expert ego (DeltaLocal) with 128 objects, on
the real tf.Example scenario when present (else a generated one of the same
padding), tiled to batch 1 and 64. Rows: log playback and IDM agents, each
without metrics, with all metrics (overlap, off-road, log divergence,
kinematic infeasibility, progress) for all objects, and with all metrics of
the SDC alone, off-road exact (`sdc`, what the evaluator computes). The
per-scenario metric precompute (road-edge grid index) runs inside the timed
function. Compile time is reported separately. Waymax on this machine (`docs/WAYMAX.md`): about 5
scenario-steps/s with 128 objects and overlap + off-road.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import sys
import time

import jax

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax.data import datatypes  # noqa: E402
from cplanner_jax.sim import dynamics as dynamics_lib  # noqa: E402
from cplanner_jax.sim import env  # noqa: E402
from cplanner_jax.sim import metrics as metrics_lib  # noqa: E402
from cplanner_jax.sim.agents import expert  # noqa: E402
from cplanner_jax.sim.config import PROTOCOL  # noqa: E402

REAL = (pathlib.Path(__file__).resolve().parents[2] / 'shared' / 'data' /
        'womd' / 'motion_data_one_example.tfrecord')
RESULTS = pathlib.Path(__file__).resolve().parent / 'results'


def _scenario() -> tuple[datatypes.Scenario, str]:
  if REAL.exists():
    from cplanner_jax.data import reader  # pylint: disable=g-import-not-at-top
    return next(iter(reader.read_scenarios(str(REAL)))), 'real tf.Example'
  from cplanner_jax.data import testing  # pylint: disable=g-import-not-at-top
  padding = datatypes.PaddingConfig()
  return (testing.random_scenario(0, padding, num_valid_objects=128),
          'generated')


def _make(agents: str, metrics: str, chunk: int):
  """`metrics`: 'none'; 'all' (every metric, all objects, off-road by the
  grid index); 'sdc' (every metric of the SDC alone, off-road exact: what
  the evaluator computes)."""
  config = dataclasses.replace(PROTOCOL, agents=agents)
  policy = expert.make_expert_policy(dynamics_lib.get_dynamics('delta_local'))

  def one(scenario, rng):
    state = env.reset(scenario, config)
    metrics_fn = None
    if metrics == 'all':
      context = metrics_lib.build_metric_context(scenario)
      metrics_fn = lambda st: metrics_lib.compute_metrics(st, context)
    elif metrics == 'sdc':
      metrics_fn = metrics_lib.make_sdc_metrics_fn(
          scenario, metrics_lib.ALL_METRICS)
    out = env.rollout(state, policy=policy, params=None, rng=rng,
                      config=config, metrics_fn=metrics_fn)
    return out.final_state.sim_trajectory.x, out.metrics

  # Scenarios run `chunk` at a time (vmapped), the chunks one after the
  # other: the per-step working set (128 x 128 overlap pairs, 512 corners x
  # ~150 road-edge candidates per scenario) then stays in cache.
  return jax.jit(lambda s, r: jax.lax.map(lambda a: one(*a), (s, r),
                                          batch_size=chunk))


def _time(fn, args, repeats: int) -> tuple[float, float]:
  start = time.perf_counter()
  compiled = fn.lower(*args).compile()
  compile_s = time.perf_counter() - start
  best = float('inf')
  for _ in range(repeats):
    start = time.perf_counter()
    jax.block_until_ready(compiled(*args))
    best = min(best, time.perf_counter() - start)
  return compile_s, best


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--out', default=str(RESULTS / 'sim_throughput.json'))
  parser.add_argument('--quick', action='store_true',
                      help='batch 1 and 8 only, one repeat')
  parser.add_argument('--chunk', type=int, default=4,
                      help='scenarios vmapped together inside a batch')
  parser.add_argument('--agents', default='log,idm')
  args = parser.parse_args()

  scenario, source = _scenario()
  num_objects = scenario.log_trajectory.num_objects
  steps = 80
  batches = (1, 8) if args.quick else (1, 64)
  # Best of 3 runs at batch 1 and of 2 at batch 64 (a shared machine).
  repeats = 1 if args.quick else 3
  rows = []
  for agents in args.agents.split(','):
    for metrics in ('none', 'all', 'sdc'):
      fn = _make(agents, metrics, args.chunk)
      for batch in batches:
        scenarios = datatypes.stack_scenarios([scenario] * batch)
        rngs = jax.random.split(jax.random.PRNGKey(0), batch)
        compile_s, run_s = _time(fn, (scenarios, rngs),
                                 repeats if batch == 1 else 2)
        rows.append({
            'agents': agents, 'metrics': metrics,
            'batch': batch, 'chunk': min(batch, args.chunk),
            'objects': num_objects,
            'compile_s': round(compile_s, 2),
            'rollout_s': round(run_s, 4),
            'scenario_steps_per_s': round(batch * steps / run_s, 1),
            'agent_steps_per_s': round(batch * steps * num_objects / run_s),
        })
        print(rows[-1], flush=True)

  # The per-scenario precompute alone (inside the rows above already).
  build = jax.jit(jax.vmap(metrics_lib.build_metric_context))
  scenarios = datatypes.stack_scenarios([scenario] * 8)
  jax.block_until_ready(build(scenarios))
  start = time.perf_counter()
  jax.block_until_ready(build(scenarios))
  context_ms = (time.perf_counter() - start) / 8 * 1e3

  header = ('| agents | metrics | batch (chunk) | compile s | rollout s | '
            'scenario-steps/s | agent-steps/s |')
  print(f'\n{source} scenario, {num_objects} objects, {steps} steps, '
        f'{os.cpu_count()} CPU cores (shared), jax {jax.__version__}')
  print(header)
  print('|---|---|---|---|---|---|---|')
  for r in rows:
    print(f'| {r["agents"]} | {r["metrics"]} | {r["batch"]} ({r["chunk"]}) | '
          f'{r["compile_s"]} | {r["rollout_s"]} | '
          f'{r["scenario_steps_per_s"]:,} | {r["agent_steps_per_s"]:,} |')
  print(f'metric context (road-edge index + log arc length): '
        f'{context_ms:.1f} ms per scenario (batch 8)')
  write_results(args.out, {
      'source': source, 'objects': num_objects, 'steps': steps,
      'cpu_count': os.cpu_count(), 'jax': jax.__version__, 'rows': rows,
      'context_ms_per_scenario': round(context_ms, 2)})


if __name__ == '__main__':
  main()
