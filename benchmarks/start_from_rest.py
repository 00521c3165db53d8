"""Does a trained planner stay at rest where its log is at rest?

    .venv/bin/python benchmarks/start_from_rest.py \
        --checkpoint checkpoints/demo runs/agg_consistency_seed1 ... \
        [--data 'data_cache/suite/validation_500/validation.tfrecord*'] \
        [--max-scenarios 0] [--frames 10 15] \
        [--out benchmarks/results/start_from_rest.json]

For every scenario of `--data` whose SDC's log is at rest at the current
frame (`failure_by_family.sdc_at_rest`: a car held in a queue, at a stop
line), each checkpoint's policy, built as the evaluator builds it
(`evaluation.load_learned_policy`), plans from the log-replay state at each
of `--frames` (tokenized as in closed loop). Reported per checkpoint and
frame: the executed step's dx (metres per step; 0.1 is 1 m/s), its median
and mean, the share above `MOVING_STEP`, and the log's own mean step there.
Every closed-loop episode starts at frame 10 from the log's state, so a
planner that leaves a queue at cruising speed here runs into the car ahead
(docs/results/collisions.md). `--ego-speed V` plans from the same states
with the ego's speed set to V m/s: a planner that reads its own speed
steps about V / 10 m. Writes JSON beside the table.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._checkpoints import load_plan_step_policy  # noqa: E402
from benchmarks._results import write_results  # noqa: E402
from benchmarks.failure_by_family import sdc_at_rest  # noqa: E402

from cplanner_jax import tokenize  # noqa: E402
from cplanner_jax.data import reader  # noqa: E402
from cplanner_jax.models import actions as actions_lib  # noqa: E402
from cplanner_jax.planning import checkpoint as checkpoint_lib  # noqa: E402
from cplanner_jax.train import dataset as dataset_lib  # noqa: E402
from cplanner_jax.train import samples as samples_lib  # noqa: E402

# m per step (1 m/s at 10 Hz): a step above it has left the rest.
MOVING_STEP = 0.1


def at_rest_scenarios(spec: str, max_scenarios: int = 0) -> list:
  """The scenarios among the first `max_scenarios` of `spec` (0: all) whose
  SDC's log is at rest at the current frame."""
  scenarios = []
  for number, scenario in enumerate(reader.read_scenarios(spec)):
    if max_scenarios and number == max_scenarios:
      break
    if sdc_at_rest(scenario):
      scenarios.append(scenario)
  if not scenarios:
    raise SystemExit(f'--data={spec!r}: no scenario starts at rest')
  return scenarios


def with_ego_speed(state, speed):
  """`state` with the SDC's current velocity set to `speed` m/s along its
  heading (what the tokenizer reads as the ego's speed)."""
  traj, t = state.sim_trajectory, state.timestep
  sdc = state.sdc_index
  yaw = traj.yaw[sdc, t]
  return state.replace(sim_trajectory=traj.replace(
      vel_x=traj.vel_x.at[sdc, t].set(speed * jnp.cos(yaw)),
      vel_y=traj.vel_y.at[sdc, t].set(speed * jnp.sin(yaw))))


def first_steps(path: str, scenarios: list, frames, seed: int,
                ego_speeds=(None,)) -> dict:
  """{(frame, ego speed): {'planner': dx [S], 'log': dx [S]}} for one
  checkpoint, loaded and compiled once; an ego speed of None plans from the
  logged state, a number from the same state with the ego's speed set to it
  (does the first step follow the ego's own speed?)."""
  planner, params, _ = checkpoint_lib.load_planner(path, '--checkpoint')
  learned = load_plan_step_policy(planner.kind, path)
  stored = [dataset_lib.training_scenario(s, planner.tokenizer)
            for s in scenarios]
  batch = jax.tree.map(lambda *a: jnp.asarray(np.stack(a)), *stored)
  keys = jax.random.split(jax.random.key(seed), len(scenarios))

  def plan(scenario, key, t, speed, set_speed):
    state = samples_lib.log_replay_state(scenario, t)
    if set_speed:
      state = with_ego_speed(state, speed)
    observation = tokenize.tokenize(state, scenario.static,
                                    planner.tokenizer)
    sdc = jnp.argmax(scenario.object_metadata.is_sdc)
    logged, _ = actions_lib.expert_action_targets(
        scenario.log_trajectory, sdc, t, 1)
    return learned.policy(params, observation, key).data[0], logged[0, 0]

  # One program for the logged speed and one for every set speed.
  run = jax.jit(jax.vmap(plan, in_axes=(0, 0, None, None, None)),
                static_argnums=4)
  out = {}
  for speed in ego_speeds:
    for t in frames:
      planned, logged = run(batch, keys, jnp.int32(t),
                            jnp.float32(0.0 if speed is None else speed),
                            speed is not None)
      out[t, speed] = {'planner': np.asarray(planned),
                       'log': np.asarray(logged)}
  return out


def summary(steps: dict) -> dict:
  dx = steps['planner']
  return {'scenarios': int(dx.size),
          'median_dx': float(np.median(dx)), 'mean_dx': float(dx.mean()),
          'share_moving': float((dx > MOVING_STEP).mean()),
          'log_mean_dx': float(steps['log'].mean())}


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument('--checkpoint', nargs='+', required=True)
  parser.add_argument(
      '--data', default='data_cache/suite/validation_500/validation.tfrecord*')
  parser.add_argument('--max-scenarios', type=int, default=0,
                      help='read only the first this many (0: all)')
  parser.add_argument('--frames', type=int, nargs='+', default=[10, 15])
  parser.add_argument('--seed', type=int, default=0)
  parser.add_argument('--ego-speed', type=float, nargs='+', default=None,
                      help='m/s: plan with the ego\'s speed set to each '
                      '(default: the logged 0)')
  parser.add_argument('--out',
                      default='benchmarks/results/start_from_rest.json')
  args = parser.parse_args(argv)
  scenarios = at_rest_scenarios(args.data, args.max_scenarios)
  results = {}
  print(f'{len(scenarios)} scenarios whose SDC starts at rest ({args.data})')
  speeds = args.ego_speed or [None]
  print('| checkpoint | frame | ego speed (m/s) | median dx (m/step) | '
        f'mean dx | share > {MOVING_STEP} | log mean dx |')
  print('|---|---|---|---|---|---|---|')
  for path in args.checkpoint:
    results[path] = {}
    steps = first_steps(path, scenarios, args.frames, args.seed, speeds)
    for (t, speed), row in steps.items():
      label = 'logged' if speed is None else f'{speed:g}'
      row = summary(row)
      results[path][f'frame {t}, ego speed {label}'] = row
      print(f"| {path} | {t} | {label} | {row['median_dx']:.3f} | "
            f"{row['mean_dx']:.3f} | {row['share_moving']:.2f} | "
            f"{row['log_mean_dx']:.3f} |")
  write_results(args.out, {'data': args.data, 'frames': args.frames,
                           'ego_speed': args.ego_speed,
                           'moving_step': MOVING_STEP, 'results': results})


if __name__ == '__main__':
  main()
