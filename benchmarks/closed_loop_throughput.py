"""Throughput of the fused closed loop against its parts.

    .venv/bin/python benchmarks/closed_loop_throughput.py [--runs 3]
        [--batches 1,64] [--models demo,paper] [--paper-steps 80]

Per (model, batch), jitted and after a warm-up, the median of `--runs`
calls of:
  * fused: the evaluator's own rollout (`evaluation.Evaluator.rollout` with
    the planner as the ego policy: tokenize, encode, sample, dynamics, IDM
    agents and the protocol's metrics in one `lax.scan`);
  * planner alone: tokenize and plan at every step on the log-replay states
    of the same scenarios, mapped over the batch the same way;
  * simulator alone: the same rollout with the planner's actions replayed
    from an array (dynamics, IDM agents and metrics, no tokenizer, no
    network).
Reports scenario-steps/s of each and fused / (planner + simulator); the
goal is at most 1.1. Models: 'demo' is `checkpoints/demo`'s planner (its
trained weights), 'paper' the paper-size consistency planner (untrained
weights: the time does not depend on them). On CPU the paper planner at
batch 64 runs `--paper-steps` steps per episode (the JSON says how many).
Writes benchmarks/results/closed_loop_throughput.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import pathlib
import sys

import jax
import jax.numpy as jnp

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax import evaluation, tokenize  # noqa: E402
from cplanner_jax.configs import planner as planner_config  # noqa: E402
from cplanner_jax.data import datatypes  # noqa: E402
from cplanner_jax.models import example_observation, make_planner  # noqa: E402
from cplanner_jax.planning import PolicyConfig, make_policy  # noqa: E402
from cplanner_jax.planning import checkpoint as checkpoint_lib  # noqa: E402
from cplanner_jax.planning import latency  # noqa: E402
from cplanner_jax.scenarios import generate  # noqa: E402
from cplanner_jax.sim import env  # noqa: E402
from cplanner_jax.sim import metrics as metrics_lib  # noqa: E402
from cplanner_jax.sim.config import PROTOCOL  # noqa: E402
from cplanner_jax.sim.dynamics.base import Action  # noqa: E402

CHUNK = 4  # the evaluator's default chunk size


def _scenarios(batch: int) -> datatypes.Scenario:
  """`batch` scenarios: 4 generated ones (one per family kind), tiled."""
  config = generate.load_config()
  base = [generate.generate_one(f, 'validation', 0, i, config)[0]
          for i, f in enumerate(('cruise', 'cut_in', 'right_turn',
                                 'lead_brake'))]
  return datatypes.stack_scenarios([base[i % 4] for i in range(batch)])


def _model(name: str):
  """(planner, params, tokenizer, generative config)."""
  if name == 'demo':
    planner, params, train_config = checkpoint_lib.load_planner(
        ROOT / 'checkpoints' / 'demo')
    return (planner, params, planner.tokenizer,
            checkpoint_lib.generative_config(train_config))
  config = planner_config.get_config('paper')
  config.kind = 'consistency'
  tokenizer = tokenize.TokenizerConfig()
  planner = make_planner(config, tokenizer)
  params = jax.jit(planner.init)(jax.random.key(0),
                                 example_observation((1,)))['params']
  from cplanner_jax import generative  # pylint: disable=g-import-not-at-top
  return planner, params, tokenizer, generative.GenerativeConfig()


def _planner_alone(policy, tokenizer, num_steps: int):
  """Jitted fn(scenarios, statics, params, keys) -> checksum: tokenize and
  plan at each of `num_steps` log-replay states per scenario."""

  def one(scenario, static, params, key):
    state = env.reset(scenario, PROTOCOL).replace(
        sim_trajectory=scenario.log_trajectory)
    observe = tokenize.make_observation_fn(static, tokenizer)

    def body(total, step):
      current = state.replace(
          timestep=jnp.int32(datatypes.CURRENT_TIME_INDEX) + step)
      action = policy(params, observe(current), jax.random.fold_in(key, step))
      return total + jnp.sum(action.data), None

    total, _ = jax.lax.scan(body, jnp.float32(0),
                            jnp.arange(num_steps, dtype=jnp.int32))
    return total

  def run(scenarios, statics, params, keys):
    return jax.lax.map(lambda a: one(a[0], a[1], params, a[2]),
                       (scenarios, statics, keys),
                       batch_size=min(CHUNK, keys.shape[0]))

  return jax.jit(run)


def _simulator_alone(sim_config):
  """Jitted fn(scenarios, actions [B, S, 3]) -> metrics: the rollout with
  the ego's actions replayed, IDM agents and the protocol's metrics."""

  def replay(actions, state, rng):
    del rng
    step = state.timestep - datatypes.CURRENT_TIME_INDEX
    return Action.create(actions[step])

  def one(scenario, actions):
    out = env.rollout(env.reset(scenario, sim_config), policy=replay,
                      params=actions, rng=jax.random.key(0),
                      config=sim_config,
                      metrics_fn=metrics_lib.make_sdc_metrics_fn(
                          scenario, evaluation.STEP_METRICS))
    return out.metrics

  def run(scenarios, actions):
    return jax.lax.map(lambda a: one(*a), (scenarios, actions),
                       batch_size=min(CHUNK, actions.shape[0]))

  return jax.jit(run)


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--runs', type=int, default=3)
  parser.add_argument('--batches', default='1,64')
  parser.add_argument('--models', default='demo,paper')
  parser.add_argument('--paper-steps', type=int, default=80,
                      help='episode steps of the paper planner at batch > 1')
  parser.add_argument('--out', default=str(
      ROOT / 'benchmarks' / 'results' / 'closed_loop_throughput.json'))
  args = parser.parse_args()
  rows = []
  for model in args.models.split(','):
    planner, params, tokenizer, generative_config = _model(model)
    policy = make_policy(planner, generative_config, PolicyConfig(steps=1))
    for batch in (int(b) for b in args.batches.split(',')):
      num_steps = (args.paper_steps if model == 'paper' and batch > 1
                   else PROTOCOL.num_steps)
      sim_config = dataclasses.replace(PROTOCOL, num_steps=num_steps)
      scenarios = _scenarios(batch)
      statics = tokenize.build_static_batch(scenarios, tokenizer)
      keys = evaluation.scenario_keys(jax.random.key(0), 0, batch)
      fused = evaluation.Evaluator(
          sim_config, policy, chunk_size=min(CHUNK, batch),
          tokenizer=tokenizer, save_plans=False).rollout
      fused_ms = latency.median_ms(fused, (scenarios, keys, params, statics),
                                   args.runs)
      # The planner's own actions, replayed by the simulator alone.
      actions = _actions(sim_config, policy, tokenizer, scenarios, keys,
                         params, statics)
      sim_ms = latency.median_ms(_simulator_alone(sim_config),
                                 (scenarios, actions), args.runs)
      planner_ms = latency.median_ms(
          _planner_alone(policy, tokenizer, num_steps),
          (scenarios, statics, params, keys), args.runs)
      steps = batch * num_steps
      rows.append({
          'model': model, 'batch': batch, 'num_steps': num_steps,
          'fused_ms': fused_ms, 'planner_ms': planner_ms, 'sim_ms': sim_ms,
          'fused_steps_per_s': steps / (fused_ms / 1e3),
          'planner_steps_per_s': steps / (planner_ms / 1e3),
          'sim_steps_per_s': steps / (sim_ms / 1e3),
          'fused_over_parts': fused_ms / (planner_ms + sim_ms),
          'runs': args.runs})
      print(rows[-1], flush=True)
  print(f'\njax {jax.__version__}; {os.cpu_count()} CPU cores (shared); '
        f'median of {args.runs} runs; scenario-steps/s')
  print('| model | batch | steps | fused | planner alone | simulator alone |'
        ' fused / (planner + sim) |')
  print('|---|---|---|---|---|---|---|')
  for r in rows:
    print(f"| {r['model']} | {r['batch']} | {r['num_steps']} | "
          f"{r['fused_steps_per_s']:.0f} | {r['planner_steps_per_s']:.0f} | "
          f"{r['sim_steps_per_s']:.0f} | {r['fused_over_parts']:.2f} |")
  write_results(args.out, {'jax': jax.__version__,
                           'cpu_count': os.cpu_count(), 'goal': 1.1,
                           'rows': rows})


def _actions(sim_config, policy, tokenizer, scenarios, keys, params,
             statics) -> jax.Array:
  """The ego's actions `[B, S, 3]` of the fused closed loop."""

  def one(scenario, key, static):
    out = env.rollout(env.reset(scenario, sim_config), policy=policy,
                      params=params, rng=key, config=sim_config,
                      observation_fn=tokenize.make_observation_fn(
                          static, tokenizer))
    return out.ego_actions.data

  return jax.jit(lambda s, k, st: jax.lax.map(
      lambda a: one(*a), (s, k, st), batch_size=min(CHUNK, k.shape[0])))(
          scenarios, keys, statics)


if __name__ == '__main__':
  main()
