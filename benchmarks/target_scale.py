"""The scale of the training targets the generative decoders see, per
action dimension, against the sigma_data their preconditioning assumes.

    .venv/bin/python benchmarks/target_scale.py \
        --checkpoint runs/agg_diffusion_seed0 \
        [--data 'data_cache/suite/train_4000/train.tfrecord*'] \
        [--num-scenarios 16] [--frames-per-scenario 4] [--no-gradients]

The action standardisation (`models/actions.py`) is fitted on the logged
expert steps alone (`train/action_statistics.py`), so log-replay targets
have std sigma_data per dimension. The default recipe's samples are
states off the log (perturbed starts, aggregated rollouts), labelled with
the expert's correction (`train/samples.py`); a 1 m lateral offset
corrected over 10 steps is a dy of 0.1 m a step, ~13 standardised units
where the logged dy's std is 0.5. This measures it on `--num-scenarios`
scenarios of `--data`, `--frames-per-scenario` frames each, the
checkpoint's sample config and statistics, for three sample kinds: the
log-replay samples, every sample perturbed (the checkpoint's perturbation
ranges), and every sample aggregated (driven `rollout_steps` by the
checkpoint's own EMA policy, as the trainer does with
`data.aggregation.frames` = `frames_per_scenario`). Per kind and
dimension: the std of the standardised targets over sigma_data, the 99th
percentile and the maximum of |target| / sigma_data.

With a diffusion checkpoint and without `--no-gradients` it also takes,
for the log and aggregated samples, EDM's weighted L2 (the training loss
at one fixed sigma, `generative.edm_loss`'s weighting) and its gradient
norm at the checkpoint's EMA parameters at sigma in `SIGMAS`, the loss of
all three dimensions and of dy alone and of dx and dyaw alone: which end
of the noise range and which dimension the clipped update is made of.
Prints the tables and writes benchmarks/results/target_scale.json.
Trains nothing; about 3 minutes on 2 shared cores with the defaults.
"""

from __future__ import annotations

import argparse
import dataclasses
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks import recovery_diagnostic as diagnostic  # noqa: E402
from benchmarks._results import write_results  # noqa: E402

from cplanner_jax.data import datatypes  # noqa: E402
from cplanner_jax.models import Planner  # noqa: E402
from cplanner_jax.models import actions as actions_lib  # noqa: E402
from cplanner_jax.planning import checkpoint as checkpoint_lib  # noqa: E402
from cplanner_jax.planning import policy as policy_lib  # noqa: E402
from cplanner_jax.train import samples as samples_lib  # noqa: E402
from cplanner_jax.train import trainer as trainer_lib  # noqa: E402

SIGMAS = (0.002, 0.01, 0.05, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 28.0, 80.0)
# Which entries of (dx, dy, dyaw) each gradient row's loss keeps.
DIMENSION_SETS = (('all', (1.0, 1.0, 1.0)), ('dy', (0.0, 1.0, 0.0)),
                  ('dx+dyaw', (1.0, 0.0, 1.0)))


def scale_summary(values: np.ndarray, sigma_data: float) -> dict:
  """Per dimension of standardised targets `values [M, 3]`: std, p99 and
  max of |value|, each over sigma_data (1, about 2.6 and a few for
  Gaussian targets at the preconditioning's scale)."""
  values = np.asarray(values, np.float64).reshape(-1,
                                                  actions_lib.ACTION_DIM)
  if not len(values):
    raise ValueError('scale_summary: no valid target')
  magnitude = np.abs(values) / sigma_data
  return {name: {'std_over_sigma_data': float(values[:, d].std() /
                                              sigma_data),
                 'p99_over_sigma_data': float(np.percentile(magnitude[:, d],
                                                            99)),
                 'max_over_sigma_data': float(magnitude[:, d].max())}
          for d, name in enumerate(actions_lib.NAMES)}


def sample_configs(base: samples_lib.SampleConfig, frames: int) -> dict:
  """The three sample kinds' configs, `frames` a scenario."""
  base = dataclasses.replace(base, frames_per_scenario=frames)
  off = dict(perturbation=samples_lib.PerturbationConfig(),
             aggregation=samples_lib.AggregationConfig())
  return {
      'log': dataclasses.replace(base, **off),
      'perturbed': dataclasses.replace(
          base, aggregation=samples_lib.AggregationConfig(),
          perturbation=dataclasses.replace(base.perturbation,
                                           probability=1.0)),
      'aggregated': dataclasses.replace(
          base, perturbation=samples_lib.PerturbationConfig(),
          aggregation=dataclasses.replace(base.aggregation, frames=frames)),
  }


def make_level_gradient_fn(planner: Planner, edm):
  """`fn(params, observation [M], a [M, 3], mask [M, 3], sigma, key, dims
  [3]) -> (loss, gradient norm)` of EDM's weighted L2 at one sigma over
  the entries `dims` keeps."""

  def loss(params, observation, a, mask, sigma, key, dims):
    encoding = planner.apply({'params': params}, observation, True,
                             method=Planner.encode)
    denoise = policy_lib.denoiser_fn(planner, params, encoding, edm)
    x = a + sigma * jax.random.normal(key, a.shape)
    sd = edm.sigma_data
    weight = (sigma ** 2 + sd ** 2) / (sigma * sd) ** 2
    kept = mask * dims
    err = weight * (denoise(x, jnp.full(a.shape[:-1], sigma)) - a) ** 2
    return jnp.sum(err * kept) / jnp.maximum(jnp.sum(kept), 1.0)

  grad = jax.value_and_grad(loss)
  return jax.jit(lambda *args: (lambda lg: (lg[0], optax.tree.norm(lg[1])))(
      grad(*args)))


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument('--checkpoint', required=True,
                      help='a training workdir (config.json, its EMA)')
  parser.add_argument('--data', default=(
      'data_cache/suite/train_4000/train.tfrecord*'),
      help='training scenarios: a file, glob or path@N')
  parser.add_argument('--num-scenarios', type=int, default=16)
  parser.add_argument('--frames-per-scenario', type=int, default=4)
  parser.add_argument('--seed', type=int, default=0)
  parser.add_argument('--no-gradients', action='store_true')
  parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                           'target_scale.json'))
  args = parser.parse_args(argv)
  planner, params, config = checkpoint_lib.load_planner(args.checkpoint,
                                                        '--checkpoint')
  gen = checkpoint_lib.generative_config(config)
  if planner.kind not in ('consistency', 'diffusion'):
    raise SystemExit(f'--checkpoint={args.checkpoint!r}: a {planner.kind} '
                     'planner has no sigma_data')
  sigma_data = (gen.edm.sigma_data if planner.kind == 'diffusion' else
                gen.consistency.schedule.sigma_data)
  base = trainer_lib.sample_config(config.data, planner.tokenizer,
                                  planner.action_space)
  scenarios = diagnostic.read_scenarios(args.data, args.num_scenarios,
                                        datatypes.PaddingConfig())
  batch = diagnostic.training_scenarios(scenarios, base.tokenizer)
  drive = diagnostic.checkpoint_drive(planner, gen, config, params)
  f = args.frames_per_scenario
  results = {'checkpoint': args.checkpoint, 'kind': planner.kind,
             'sigma_data': sigma_data, 'data': args.data,
             'num_scenarios': len(scenarios), 'frames_per_scenario': f,
             'action_std': list(planner.action_space.std or ()),
             'scale': {}, 'gradients': {}}
  level_fn = (make_level_gradient_fn(planner, gen.edm)
              if planner.kind == 'diffusion' and not args.no_gradients
              else None)
  for name, sample_config in sample_configs(base, f).items():
    start = time.time()
    policy = drive if sample_config.aggregation.frames else None
    samples = jax.jit(lambda b, k: samples_lib.make_samples(
        b, k, sample_config, policy))(batch, jax.random.key(args.seed))
    a = np.asarray(actions_lib.flatten(samples.targets)).reshape(-1, 3)
    valid = np.asarray(samples.mask).reshape(-1)
    results['scale'][name] = scale_summary(a[valid], sigma_data)
    print(f'{name}: {valid.sum()} samples, {time.time() - start:.0f} s',
          flush=True)
    if level_fn is None or name == 'perturbed':
      continue
    observation = jax.tree.map(
        lambda x: x.reshape((-1,) + x.shape[2:]), samples.observation)
    mask = np.repeat(valid[:, None], 3, -1).astype(np.float32)
    rows = []
    for sigma in SIGMAS:
      key = jax.random.fold_in(jax.random.key(args.seed), int(sigma * 1000))
      row = {'sigma': sigma}
      for label, dims in DIMENSION_SETS:
        loss, norm = level_fn(params, observation, jnp.asarray(a),
                              jnp.asarray(mask), jnp.float32(sigma), key,
                              jnp.asarray(dims, jnp.float32))
        row[label] = {'loss': float(loss), 'grad_norm': float(norm)}
      rows.append(row)
    results['gradients'][name] = rows

  print(f'\n{args.checkpoint} ({planner.kind}): standardised targets over '
        f'sigma_data = {sigma_data}, {len(scenarios)} scenarios x {f} '
        f'frames of {args.data}')
  print('\n| samples | dim | std / sd | p99 abs / sd | max abs / sd |')
  print('|---|---|---|---|---|')
  for name, per_dim in results['scale'].items():
    for dim, s in per_dim.items():
      print(f"| {name} | {dim} | {s['std_over_sigma_data']:.2f} | "
            f"{s['p99_over_sigma_data']:.2f} | "
            f"{s['max_over_sigma_data']:.2f} |")
  for name, rows in results['gradients'].items():
    print(f'\nEDM weighted L2 at one sigma, {name} samples: loss '
          '(gradient norm)\n')
    print('| sigma | ' + ' | '.join(l for l, _ in DIMENSION_SETS) + ' |')
    print('|---' * (1 + len(DIMENSION_SETS)) + '|')
    for row in rows:
      print(f"| {row['sigma']:g} | " + ' | '.join(
          f"{row[l]['loss']:.3g} ({row[l]['grad_norm']:.3g})"
          for l, _ in DIMENSION_SETS) + ' |')
  write_results(args.out, results)


if __name__ == '__main__':
  main()
