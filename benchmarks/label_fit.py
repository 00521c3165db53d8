"""Does a trained planner fit its own training labels? dx by the log's speed.

    .venv/bin/python benchmarks/label_fit.py \
        --checkpoint runs/agg_consistency_seed0 runs/agg_mlp_seed0 ... \
        [--data 'data_cache/suite/train_4000/train.tfrecord*'] \
        [--max-scenarios 400] [--draws 3] \
        [--out benchmarks/results/label_fit.json]

For each checkpoint, the samples its training drew (`samples.make_samples`
with the workdir's own data config, one frame per scenario, `--draws`
draws of frame and key per scenario), every one a state the checkpoint's
own policy reached after `aggregation.rollout_steps` steps from the log
(aggregation forced on for a workdir trained without it), labelled with the
expert's correction. The policy, built as the evaluator builds it, then
plans from each of those states. Reported per bucket of the log's own next
step at the frame (at rest below 0.01 m, i.e. 0.1 m/s; then 0.5 and 1 m
per step): the samples, the medians of the label's dx, the planner's dx,
their signed and absolute difference (m per step; 0.1 is 1 m/s), and the
median ego speed (m/s) in those states. A planner that fits its labels has
errors near 0 in every bucket; one that regresses dx toward the mean is
fast at rest and slow at speed (docs/results/collisions.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._checkpoints import load_plan_step_policy  # noqa: E402
from benchmarks._results import write_results  # noqa: E402

from cplanner_jax import tokenize  # noqa: E402
from cplanner_jax.data import reader  # noqa: E402
from cplanner_jax.models import actions as actions_lib  # noqa: E402
from cplanner_jax.planning import checkpoint as checkpoint_lib  # noqa: E402
from cplanner_jax.train import dataset as dataset_lib  # noqa: E402
from cplanner_jax.train import samples as samples_lib  # noqa: E402
from cplanner_jax.train import trainer as trainer_lib  # noqa: E402

# (name, low, high) of the log's next step dx, m per step.
BUCKETS = (('at rest (< 0.01)', -np.inf, 0.01), ('0.01-0.5', 0.01, 0.5),
           ('0.5-1', 0.5, 1.0), ('>= 1', 1.0, np.inf))


def read_batch(spec: str, max_scenarios: int, tokenizer) -> tuple:
  """(stacked `TrainingScenario [S]`, S) of the first `max_scenarios`."""
  stored = []
  for number, scenario in enumerate(reader.read_scenarios(spec)):
    if number == max_scenarios:
      break
    stored.append(dataset_lib.training_scenario(scenario, tokenizer))
  if not stored:
    raise SystemExit(f'--data={spec!r}: no scenario')
  return jax.tree.map(lambda *a: jnp.asarray(np.stack(a)), *stored), len(
      stored)


def fit(path: str, spec: str, max_scenarios: int, draws: int,
        seed: int) -> dict:
  """{'label', 'planner', 'log', 'speed'} arrays `[S * draws]` (m per step,
  m/s) and 'valid' of one checkpoint."""
  planner, params, config = checkpoint_lib.load_planner(path, '--checkpoint')
  learned = load_plan_step_policy(planner.kind, path)
  sample_cfg = trainer_lib.sample_config(config.data, planner.tokenizer,
                                         planner.action_space)
  aggregation = sample_cfg.aggregation
  if not aggregation.frames:
    aggregation = dataclasses.replace(aggregation, frames=1)
  sample_cfg = dataclasses.replace(
      sample_cfg, frames_per_scenario=1, aggregation=dataclasses.replace(
          aggregation, frames=1))
  batch, _ = read_batch(spec, max_scenarios, planner.tokenizer)
  policy = lambda observation, rng: learned.policy(params, observation,
                                                   rng).data

  def one_draw(key):
    k_samples, k_plan = jax.random.split(key)
    samples = samples_lib.make_samples(batch, k_samples, sample_cfg, policy)
    observation = jax.tree.map(lambda a: a[:, 0], samples.observation)
    speed = tokenize.ego_speed(observation, planner.tokenizer)
    label = actions_lib.denormalize(samples.targets[:, 0, 0],
                                    planner.action_space, ego_speed=speed)
    keys = jax.random.split(k_plan, speed.shape[0])
    planned = jax.vmap(lambda o, k: learned.policy(params, o, k).data)(
        observation, keys)
    sdc = jnp.argmax(batch.object_metadata.is_sdc, axis=-1)
    logged, mask = actions_lib.expert_action_targets(
        batch.log_trajectory, sdc, samples.frames[:, 0], 1)
    return {'label': label[:, 0], 'planner': planned[:, 0],
            'log': logged[:, 0, 0], 'speed': speed,
            'valid': mask[:, 0] & samples.mask[:, 0, 0] &
                     samples.aggregated[:, 0]}

  run = jax.jit(one_draw)
  rows = [jax.device_get(run(key)) for key in
          jax.random.split(jax.random.key(seed), draws)]
  return {name: np.concatenate([np.asarray(r[name]) for r in rows])
          for name in rows[0]}


def summary(values: dict) -> dict:
  out = {}
  for name, low, high in BUCKETS:
    sel = values['valid'] & (values['log'] >= low) & (values['log'] < high)
    error = values['planner'][sel] - values['label'][sel]
    median = lambda a: float(np.median(a)) if a.size else float('nan')
    out[name] = {'samples': int(sel.sum()),
                 'label_dx': median(values['label'][sel]),
                 'planner_dx': median(values['planner'][sel]),
                 'error': median(error), 'abs_error': median(np.abs(error)),
                 'ego_speed': median(values['speed'][sel])}
  return out


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument('--checkpoint', nargs='+', required=True)
  parser.add_argument('--data',
                      default='data_cache/suite/train_4000/train.tfrecord*')
  parser.add_argument('--max-scenarios', type=int, default=400)
  parser.add_argument('--draws', type=int, default=3)
  parser.add_argument('--seed', type=int, default=0)
  parser.add_argument('--out', default='benchmarks/results/label_fit.json')
  args = parser.parse_args(argv)
  results = {}
  print('| checkpoint | log step (m) | samples | label dx | planner dx | '
        'error | abs error | ego speed (m/s) |')
  print('|---|---|---|---|---|---|---|---|')
  for path in args.checkpoint:
    results[path] = summary(fit(path, args.data, args.max_scenarios,
                                args.draws, args.seed))
    for name, row in results[path].items():
      print(f"| {path} | {name} | {row['samples']} | {row['label_dx']:+.3f} "
            f"| {row['planner_dx']:+.3f} | {row['error']:+.3f} | "
            f"{row['abs_error']:.3f} | {row['ego_speed']:.2f} |")
  write_results(args.out, {'data': args.data,
                           'max_scenarios': args.max_scenarios,
                           'draws': args.draws, 'results': results})


if __name__ == '__main__':
  main()
