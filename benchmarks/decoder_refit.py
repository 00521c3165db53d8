"""Refit a diffusion planner's DiT decoder on a frozen encoder: does the
dy encoding decide how well EDM learns dx?

    .venv/bin/python benchmarks/decoder_refit.py \
        --checkpoint runs/agg_diffusion_seed0 \
        [--data 'data_cache/suite/train_4000/train.tfrecord*'] \
        [--num-scenarios 32] [--frames-per-scenario 4] [--steps 800]

Samples: `--num-scenarios` x `--frames-per-scenario` aggregated states of
`--data`, driven `rollout_steps` by the checkpoint's EMA policy (what the
default recipe trains on), labelled as the trainer labels them; the scene
encodings come from the checkpoint's encoder, frozen. The decoder is
re-initialised and trained for `--steps` on EDM's loss (clip 1, AdamW,
warm-up and cosine, as the trainer) on those samples, three times, with
the targets:
  * as encoded now (the standardised dy is 12-16 sigma_data off the log);
  * dy companded as `planner.action.compand=('dy',)` does (0.5 asinh(dy /
    0.5)), sampled through its inverse;
  * dy set to 0 (the control: the problem without dy).
Then DPM-Solver++(2M) 10 steps draws `--draws` plans per sample. Reported,
in metres (rad) a step: the error of the mean over draws and the spread
(std over draws) of dx, dy and dyaw, and the median gradient norm of the
second half. A fit to the training samples, not a generalisation test: it
isolates what the target encoding does to the same network and data.
Writes benchmarks/results/decoder_refit.json; about 3 minutes on 2 shared
cores with the defaults.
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

from cplanner_jax import generative  # noqa: E402
from cplanner_jax.data import datatypes  # noqa: E402
from cplanner_jax.models import Planner, example_observation  # noqa: E402
from cplanner_jax.models import actions as actions_lib  # noqa: E402
from cplanner_jax.planning import checkpoint as checkpoint_lib  # noqa: E402
from cplanner_jax.planning import policy as policy_lib  # noqa: E402
from cplanner_jax.train import samples as samples_lib  # noqa: E402
from cplanner_jax.train import trainer as trainer_lib  # noqa: E402

DY = 1
VARIANTS = ('as encoded', 'asinh dy', 'dy = 0 (control)')


def variant_space(space: actions_lib.ActionSpace, variant: str
                  ) -> actions_lib.ActionSpace:
  """The action encoding a variant trains and samples in: the library's
  companding of dy for 'asinh dy', the checkpoint's own otherwise."""
  if variant == 'asinh dy':
    return dataclasses.replace(space, compand=('dy',))
  return space


def encode_targets(a: jax.Array, space: actions_lib.ActionSpace,
                   variant: str) -> jax.Array:
  """The targets `[M, 3]` of a variant, from `a` encoded in `space`."""
  target = actions_lib.standardize(actions_lib.unstandardize(a, space),
                                   variant_space(space, variant))
  if variant == 'dy = 0 (control)':
    target = target.at[:, DY].set(0.0)
  return target


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument('--checkpoint', required=True)
  parser.add_argument('--data', default=(
      'data_cache/suite/train_4000/train.tfrecord*'))
  parser.add_argument('--num-scenarios', type=int, default=32)
  parser.add_argument('--frames-per-scenario', type=int, default=4)
  parser.add_argument('--steps', type=int, default=800)
  parser.add_argument('--draws', type=int, default=16)
  parser.add_argument('--lr', type=float, default=5e-4)
  parser.add_argument('--seed', type=int, default=0)
  parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                           'decoder_refit.json'))
  args = parser.parse_args(argv)
  planner, params, config = checkpoint_lib.load_planner(args.checkpoint,
                                                        '--checkpoint')
  if planner.kind != 'diffusion':
    raise SystemExit(f'--checkpoint={args.checkpoint!r}: a {planner.kind} '
                     'planner, expected diffusion')
  gen = checkpoint_lib.generative_config(config)
  edm, space, f = gen.edm, planner.action_space, args.frames_per_scenario
  base = trainer_lib.sample_config(config.data, planner.tokenizer, space)
  sample_config = dataclasses.replace(
      base, frames_per_scenario=f,
      perturbation=samples_lib.PerturbationConfig(),
      aggregation=dataclasses.replace(base.aggregation, frames=f))
  scenarios = diagnostic.read_scenarios(args.data, args.num_scenarios,
                                        datatypes.PaddingConfig())
  batch = diagnostic.training_scenarios(scenarios, sample_config.tokenizer)
  drive = diagnostic.checkpoint_drive(planner, gen, config, params)
  key = jax.random.key(args.seed)
  k_samples, k_init, k_train, k_draw = jax.random.split(key, 4)
  samples = jax.jit(lambda b, k: samples_lib.make_samples(
      b, k, sample_config, drive))(batch, k_samples)
  observation = jax.tree.map(lambda x: x.reshape((-1,) + x.shape[2:]),
                             samples.observation)
  a = jnp.asarray(np.asarray(actions_lib.flatten(samples.targets))
                  .reshape(-1, actions_lib.ACTION_DIM))
  valid = np.asarray(samples.mask).reshape(-1)
  encoding = planner.apply({'params': params}, observation, True,
                           method=Planner.encode)
  fresh = planner.init(k_init, example_observation(
      (1,), planner.tokenizer))['params']['decoder']

  def denoiser(decoder_params):
    net = policy_lib.decoder_net(planner, {**params,
                                           'decoder': decoder_params},
                                 encoding)
    return lambda x, s: generative.edm_denoiser(net, x, s, edm.sigma_data,
                                                edm.c_noise_scale)

  optimizer = optax.chain(
      optax.clip_by_global_norm(1.0),
      optax.adamw(optax.warmup_cosine_decay_schedule(
          0.0, args.lr, max(1, args.steps // 20), args.steps,
          args.lr / 100), weight_decay=0.01))
  rows = []
  for variant in VARIANTS:
    start = time.time()
    target = encode_targets(a, space, variant)

    @jax.jit
    def step(carry, k, target=target):
      decoder_params, opt_state = carry
      loss, grads = jax.value_and_grad(lambda p: generative.edm_loss(
          denoiser(p), target, jax.random.fold_in(k_train, k), edm,
          jnp.asarray(valid))[0])(decoder_params)
      updates, opt_state = optimizer.update(grads, opt_state,
                                            decoder_params)
      return ((optax.apply_updates(decoder_params, updates), opt_state),
              optax.tree.norm(grads))

    carry, norms = (fresh, optimizer.init(fresh)), []
    for k in range(args.steps):
      carry, norm = step(carry, k)
      norms.append(float(norm))
    draws = jax.jit(lambda p: jax.vmap(lambda k: generative.sample_dpm_solver(
        denoiser(p), k, a.shape, gen.dpm_solver))(
            jax.random.split(k_draw, args.draws)))(carry[0])
    raw = np.asarray(actions_lib.denormalize(  # [draws, M, 3]
        draws[..., None, :], variant_space(space, variant)))[..., 0, :]
    truth_variant = variant if variant == 'dy = 0 (control)' else 'as encoded'
    truth = np.asarray(actions_lib.denormalize(
        encode_targets(a, space, truth_variant)[:, None, :], space,
        clip=False))[:, 0]
    error = np.abs(raw.mean(0) - truth)[valid].mean(0)
    spread = raw.std(0)[valid].mean(0)
    rows.append({'variant': variant,
                 'grad_norm_median': float(np.median(norms[len(norms) // 2:])),
                 'error': dict(zip(actions_lib.NAMES, map(float, error))),
                 'spread': dict(zip(actions_lib.NAMES, map(float, spread))),
                 'seconds': round(time.time() - start, 1)})
    print(f'{variant}: {rows[-1]["seconds"]} s', flush=True)
  print(f'\n{args.checkpoint}: decoder refit on {int(valid.sum())} aggregated '
        f'samples, {args.steps} steps, DPM-10 x {args.draws} draws\n')
  print('| targets | grad norm (median) | dx err m | dx spread m | dy err m '
        '| dy spread m | dyaw err rad | dyaw spread rad |')
  print('|---|---|---|---|---|---|---|---|')
  for r in rows:
    e, s = r['error'], r['spread']
    print(f"| {r['variant']} | {r['grad_norm_median']:.2f} | {e['dx']:.3f} | "
          f"{s['dx']:.3f} | {e['dy']:.4f} | {s['dy']:.4f} | {e['dyaw']:.4f} | "
          f"{s['dyaw']:.4f} |")
  write_results(args.out, {'checkpoint': args.checkpoint, 'data': args.data,
                           'num_samples': int(valid.sum()),
                           'steps': args.steps, 'draws': args.draws,
                           'lr': args.lr, 'seed': args.seed, 'rows': rows})


if __name__ == '__main__':
  main()
