"""Tokenizer throughput: microseconds per scenario-step, against the sim step.

    .venv/bin/python benchmarks/tokenize_throughput.py [--out FILE] [--quick]

On the real tf.Example scenario when present (else a generated one with the
same padding: 128 objects, 20,000 roadgraph points), tiled to a batch, with
the default static padding (1000 road, 128 route rectangles). Rows, each
jitted over the whole batch:
  * tokenize        `tokenize(states, statics)` alone (default layout, and
                    'latentdriver');
  * env.step        one simulator step alone (IDM agents, DeltaLocal ego);
  * rollout         80 closed-loop IDM steps with the expert ego, without
                    and with `observation_fn` (the tokens feed the policy, so
                    XLA cannot drop them); the difference is the tokenizer's
                    cost inside `lax.scan`.
Static preprocessing (NumPy, once per scenario) is timed separately. Timings
are the best of a few repeats after a warm-up, on a shared CPU.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax import tokenize as tokenize_lib  # noqa: E402
from cplanner_jax.data import datatypes  # noqa: E402
from cplanner_jax.sim import dynamics as dynamics_lib  # noqa: E402
from cplanner_jax.sim import env  # noqa: E402
from cplanner_jax.sim.agents import expert  # noqa: E402
from cplanner_jax.sim.config import PROTOCOL  # noqa: E402
from cplanner_jax.sim.dynamics.base import Action  # noqa: E402

REAL = (pathlib.Path(__file__).resolve().parents[2] / 'shared' / 'data' /
        'womd' / 'motion_data_one_example.tfrecord')
RESULTS = pathlib.Path(__file__).resolve().parent / 'results'
STEPS = 80


def _scenario() -> tuple[datatypes.Scenario, str]:
  if REAL.exists():
    from cplanner_jax.data import reader  # pylint: disable=g-import-not-at-top
    return next(iter(reader.read_scenarios(str(REAL)))), 'real tf.Example'
  from cplanner_jax.data import testing  # pylint: disable=g-import-not-at-top
  return (testing.random_scenario(0, datatypes.PaddingConfig(),
                                  num_valid_objects=128), 'generated')


def _best(fn, args, repeats: int) -> tuple[float, float, float]:
  """`(compile s, best wall s, best process CPU s)` of `jax.jit(fn)(*args)`.

  CPU time (all threads of this process) is reported beside wall time
  because the machine is shared: other processes inflate wall time, much
  less this process' own CPU time.
  """
  start = time.perf_counter()
  compiled = jax.jit(fn).lower(*args).compile()
  compile_s = time.perf_counter() - start
  jax.block_until_ready(compiled(*args))
  best_wall = best_cpu = float('inf')
  for _ in range(repeats):
    wall, cpu = time.perf_counter(), time.process_time()
    jax.block_until_ready(compiled(*args))
    best_wall = min(best_wall, time.perf_counter() - wall)
    best_cpu = min(best_cpu, time.process_time() - cpu)
  return compile_s, best_wall, best_cpu


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--out',
                      default=str(RESULTS / 'tokenize_throughput.json'))
  parser.add_argument('--quick', action='store_true',
                      help='batch 1 and 8, fewer repeats, no rollouts')
  args = parser.parse_args()

  scenario, source = _scenario()
  sim_config = PROTOCOL
  default = tokenize_lib.TokenizerConfig()
  latentdriver = tokenize_lib.TokenizerConfig.for_layout('latentdriver')
  start = time.perf_counter()
  static = tokenize_lib.build_static(scenario, default)
  static_ms = (time.perf_counter() - start) * 1e3
  static_ld = tokenize_lib.build_static(scenario, latentdriver)

  batches = (1, 8) if args.quick else (1, 64)
  repeats = 3 if args.quick else 5
  expert_policy = expert.make_expert_policy(
      dynamics_lib.get_dynamics('delta_local'))
  rows = []

  def add(name, batch, compile_s, wall_s, cpu_s, steps=1):
    per_step = lambda seconds: round(seconds / (batch * steps) * 1e6, 1)
    rows.append({'what': name, 'batch': batch,
                 'compile_s': round(compile_s, 2),
                 'wall_us_per_scenario_step': per_step(wall_s),
                 'cpu_us_per_scenario_step': per_step(cpu_s)})
    print(rows[-1], flush=True)

  for batch in batches:
    scenarios = datatypes.stack_scenarios([scenario] * batch)
    states = env.reset(scenarios, sim_config)
    tile = lambda s: jax.tree.map(lambda a: np.stack([a] * batch), s)
    statics, statics_ld = tile(static), tile(static_ld)

    for name, config, st in (('tokenize (default)', default, statics),
                             ('tokenize (latentdriver)', latentdriver,
                              statics_ld)):
      add(name, batch, *_best(
          lambda s, t, c=config: tokenize_lib.tokenize(s, t, c),
          (states, st), repeats))

    actions = Action.create(jnp.zeros((batch, 3)))
    add('env.step (IDM)', batch, *_best(
        lambda s, a: env.step(s, a, sim_config), (states, actions), repeats))

    if args.quick:
      continue
    rng = jax.random.PRNGKey(0)

    def rollout(s, t, with_tokens: bool):
      if not with_tokens:
        out = env.rollout(s, policy=expert_policy, params=None, rng=rng,
                          config=sim_config)
        return out.final_state.sim_trajectory.x

      def observation_fn(state):
        return state, tokenize_lib.tokenize(state, t, default)

      def policy(params, observation, key):
        state, obs = observation
        action = expert_policy(params, state, key)
        # A vanishing dependency on the tokens keeps them in the program.
        used = 1e-30 * (jnp.sum(obs.tokens, (-2, -1)) + jnp.sum(obs.route))
        return action.replace(data=action.data + used[..., None])

      out = env.rollout(s, policy=policy, params=None, rng=rng,
                        config=sim_config, observation_fn=observation_fn)
      return out.final_state.sim_trajectory.x

    for with_tokens in (False, True):
      add(f'rollout 80 IDM steps, {"with" if with_tokens else "without"} '
          'tokens', batch, *_best(
              lambda s, t, w=with_tokens: rollout(s, t, w), (states, statics),
              max(1, repeats // 2)), steps=STEPS)

  print(f'\n{source} scenario, {scenario.log_trajectory.num_objects} objects,'
        f' {os.cpu_count()} CPU cores (shared), jax {jax.__version__}')
  print('| what | batch | compile s | wall us / scenario-step | '
        'CPU us / scenario-step |')
  print('|---|---|---|---|---|')
  for r in rows:
    print(f'| {r["what"]} | {r["batch"]} | {r["compile_s"]} | '
          f'{r["wall_us_per_scenario_step"]:,} | '
          f'{r["cpu_us_per_scenario_step"]:,} |')
  ratios = {}
  for batch in batches:
    for clock in ('wall', 'cpu'):
      cost = {r['what']: r[f'{clock}_us_per_scenario_step'] for r in rows
              if r['batch'] == batch}
      ratio = cost['tokenize (default)'] / cost['env.step (IDM)']
      ratios[f'batch {batch}, {clock}'] = round(ratio, 3)
      line = f'batch {batch} ({clock}): tokenize / env.step = {ratio:.3f}'
      if 'rollout 80 IDM steps, with tokens' in cost:
        extra = (cost['rollout 80 IDM steps, with tokens'] -
                 cost['rollout 80 IDM steps, without tokens'])
        line += f'; tokens inside the rollout add {extra:.1f} us/step'
      print(line)
  print(f'static preprocessing (NumPy): {static_ms:.1f} ms per scenario '
        f'({int(static.num_road_segments)} road, '
        f'{int(static.num_route_segments)} route rectangles)')
  write_results(args.out, {
      'source': source, 'cpu_count': os.cpu_count(), 'jax': jax.__version__,
      'rows': rows, 'tokenize_over_step': ratios,
      'static_ms_per_scenario': round(static_ms, 2)})


if __name__ == '__main__':
  main()
