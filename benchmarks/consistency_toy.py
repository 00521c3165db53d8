"""Do one-step consistency samples cover every mode? A 2-D bimodal toy.

    .venv/bin/python benchmarks/consistency_toy.py [--steps 2000] \
        [--seeds 0 1 2] [--time-scale 0.25] [--out FILE]

Data: two Gaussian modes at +(0.6, 0.6) ('A') and -(0.6, 0.6) ('B'), std
0.05, equal weights, unconditional. A small MLP (sinusoidal time embedding,
max period 10000) is trained with Adam for each consistency loss of
`cplanner_jax.generative` ('recon', 'ict', 'distill'; 'distill' from an
EDM denoiser first trained on the same data), then 512 one-step samples
f(T z, T) are scored: the share within `radius` of each mode, in neither,
and within `radius` of the origin (the modes' average, where an x0
regressor's one-step samples collapse). The EDM teacher itself is scored
with DPM-Solver++(2M), 10 logSNR steps. Training: Adam, cosine decay, batch
256, jitted `lax.scan` chunks; iCT's curriculum spans the run (K = steps);
the distillation target is an EMA (0.95) of the student; every model is
scored with an EMA (0.99) of its parameters. Prints a table and writes
`benchmarks/results/consistency_toy.json` (about 2 minutes on 2 cores).

This module is also the toy of `tests/generative/test_consistency_toy.py`
(imported by path), so the test and this table run the same code; the test
uses smaller budgets (`ToyConfig` defaults: 1500 steps, teacher 1000, one
seed).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import pathlib
import sys
import time

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np
import optax

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax import generative  # noqa: E402

RESULTS = pathlib.Path(__file__).resolve().parent / 'results'
MODES = np.array([[0.6, 0.6], [-0.6, -0.6]], np.float32)
MODE_STD = 0.05


@dataclasses.dataclass(frozen=True)
class ToyConfig:
  """Budgets of one toy run (the defaults are the test's).

  Attributes:
    steps: Adam steps of each consistency model.
    teacher_steps: Adam steps of the EDM teacher ('distill' only).
    batch: data points per step.
    lr: Adam learning rate.
    hidden: MLP width.
    eval_ema: EMA decay of the evaluated parameters (iCT keeps the student's
      EMA for evaluation; the same for every loss, for a fair table).
    target_ema: EMA decay of the distillation target network.
    num_samples: one-step samples scored.
    radius: a sample belongs to a mode within this distance of its centre.
    chunk: steps per jitted `lax.scan` call.
    cosine: decay the learning rate to 0 on a cosine (else constant).
    time_scale: the consistency network's time feature scale (None: the
      schedule's 250; 0.25 is EDM's, for comparison).
  """

  steps: int = 1500
  teacher_steps: int = 1000
  batch: int = 256
  lr: float = 2e-3
  hidden: int = 128
  eval_ema: float = 0.99
  target_ema: float = 0.95
  num_samples: int = 512
  radius: float = 0.25
  chunk: int = 100
  cosine: bool = True
  time_scale: float | None = None


def _schedule(config: ToyConfig) -> generative.KarrasSchedule:
  if config.time_scale is None:
    return generative.KarrasSchedule()
  return generative.KarrasSchedule(time_scale=config.time_scale)


def sample_data(rng: jax.Array, n: int) -> jax.Array:
  """[n, 2] points of the two-mode mixture."""
  k_mode, k_noise = jax.random.split(rng)
  centre = jnp.asarray(MODES)[jax.random.bernoulli(k_mode, 0.5, (n,))
                              .astype(jnp.int32)]
  return centre + MODE_STD * jax.random.normal(k_noise, (n, 2))


def sinusoidal_embedding(t: jax.Array, dim: int,
                         max_period: float = 10000.0) -> jax.Array:
  """[...] -> [..., dim]: cos / sin at frequencies max_period^(-i / half)."""
  half = dim // 2
  freqs = jnp.exp(-math.log(max_period) * jnp.arange(half) / half)
  angles = t[..., None] * freqs
  return jnp.concatenate([jnp.cos(angles), jnp.sin(angles)], axis=-1)


class ToyNet(nn.Module):
  """`net(x_scaled [..., 2], t_input [...]) -> [..., 2]`, a residual MLP."""

  hidden: int = 128
  depth: int = 3

  @nn.compact
  def __call__(self, x, t_input):
    emb = sinusoidal_embedding(t_input, 64)
    cond = nn.Dense(self.hidden)(nn.silu(nn.Dense(self.hidden)(emb)))
    h = nn.Dense(self.hidden)(x) + cond
    for _ in range(self.depth):
      h = h + nn.Dense(self.hidden)(nn.silu(nn.LayerNorm()(h)))
    return nn.Dense(x.shape[-1])(nn.silu(h))


def _net(model, params):
  return lambda x, t_input: model.apply(params, x, t_input)


def consistency_fn(model, params, schedule):
  return lambda x, t: generative.consistency_function(
      _net(model, params), x, t, schedule)


def denoiser_fn(model, params, sigma_data):
  return lambda x, s: generative.edm_denoiser(
      _net(model, params), x, s, sigma_data)


def _ema(ema, params, decay):
  return jax.tree.map(lambda e, p: decay * e + (1 - decay) * p, ema, params)


def _train(loss_of_params, params, config: ToyConfig, steps: int, rng,
           target_decay: float | None = None, frozen=None):
  """Adam on `loss_of_params(params, target, frozen, batch, rng, step)`.

  Returns the evaluation EMA of the parameters. `target` is an EMA of the
  parameters with `target_decay` (distillation's target network), else the
  parameters themselves (unused). `frozen` (the teacher's parameters) is an
  argument of the jitted chunk, not a closure constant: XLA would fold a
  captured array into the program, slowly.
  """
  # Cosine decay to 0: the last steps settle the sharp mode boundary.
  opt = optax.adam(optax.cosine_decay_schedule(config.lr, steps)
                   if config.cosine else config.lr)
  state = (params, opt.init(params), params, params)  # p, opt, eval, target

  def step(carry, k):
    (params, opt_state, ema, target), frozen = carry
    key = jax.random.fold_in(rng, k)
    k_data, k_loss = jax.random.split(key)
    batch = sample_data(k_data, config.batch)
    grads = jax.grad(loss_of_params)(params, target, frozen, batch, k_loss,
                                     k)
    updates, opt_state = opt.update(grads, opt_state, params)
    params = optax.apply_updates(params, updates)
    ema = _ema(ema, params, config.eval_ema)
    target = (params if target_decay is None
              else _ema(target, params, target_decay))
    return ((params, opt_state, ema, target), frozen), None

  @jax.jit
  def run_chunk(state, frozen, start):
    ks = start + jnp.arange(config.chunk)
    return jax.lax.scan(step, (state, frozen), ks)[0][0]

  for start in range(0, steps, config.chunk):
    state = run_chunk(state, frozen, start)
  # Dispatch is asynchronous: wait, so that callers time the training.
  return jax.block_until_ready(state[2])


def train_edm(config: ToyConfig, seed: int):
  """An EDM denoiser on the toy; returns (model, eval params)."""
  gen = generative.GenerativeConfig()
  model = ToyNet(config.hidden)
  rng = jax.random.PRNGKey(seed)
  params = model.init(rng, jnp.zeros((1, 2)), jnp.zeros((1,)))

  def loss(params, target, frozen, batch, key, k):
    del target, frozen, k
    den = denoiser_fn(model, params, gen.edm.sigma_data)
    return generative.edm_loss(den, batch, key, gen.edm)[0]

  return model, _train(loss, params, config, config.teacher_steps,
                       jax.random.fold_in(rng, 1))


def train_consistency(loss_name: str, config: ToyConfig, seed: int,
                      teacher=None):
  """A consistency model trained with `loss_name`; (model, eval params)."""
  cc = generative.ConsistencyConfig(
      loss=loss_name, schedule=_schedule(config),
      ict=generative.ICTConfig(total_steps=config.steps))
  schedule = cc.schedule
  model = ToyNet(config.hidden)
  rng = jax.random.PRNGKey(1000 + seed)
  params = model.init(rng, jnp.zeros((1, 2)), jnp.zeros((1,)))
  teacher_model, teacher_params = teacher or (None, None)

  def loss(params, target, teacher_params, batch, key, k):
    target_fn = teacher_den = None
    if loss_name == 'distill':
      target_fn = consistency_fn(model, target, schedule)
      teacher_den = denoiser_fn(teacher_model, teacher_params,
                                schedule.sigma_data)
    return generative.consistency_loss(
        consistency_fn(model, params, schedule), target_fn, batch, key,
        step=k, config=cc, teacher_denoiser=teacher_den)[0]

  decay = config.target_ema if loss_name == 'distill' else None
  return model, _train(loss, params, config, config.steps,
                       jax.random.fold_in(rng, 1), target_decay=decay,
                       frozen=teacher_params)


def mode_fractions(samples, radius: float) -> dict[str, float]:
  """Shares of samples near mode A, mode B, neither, and the origin."""
  samples = np.asarray(samples)
  dist = np.linalg.norm(samples[:, None, :] - MODES[None], axis=-1)
  near = dist <= radius
  return {'mode_a': float(near[:, 0].mean()),
          'mode_b': float(near[:, 1].mean()),
          'neither': float((~near.any(axis=1)).mean()),
          'mode_average': float(
              (np.linalg.norm(samples, axis=-1) <= radius).mean())}


def onestep_samples(model, params, config: ToyConfig, seed: int):
  """[num_samples, 2] one-step samples f(T z, T)."""
  schedule = _schedule(config)
  sample = jax.jit(lambda params, key: generative.sample_onestep(
      consistency_fn(model, params, schedule), key,
      (config.num_samples, 2), schedule))
  return sample(params, jax.random.PRNGKey(2000 + seed))


def dpm_samples(model, params, config: ToyConfig, seed: int):
  """[num_samples, 2] EDM samples, DPM-Solver++(2M) on the default grid."""
  gen = generative.GenerativeConfig()
  sample = jax.jit(lambda params, key: generative.sample_dpm_solver(
      denoiser_fn(model, params, gen.edm.sigma_data), key,
      (config.num_samples, 2), gen.dpm_solver))
  return sample(params, jax.random.PRNGKey(3000 + seed))


def run(config: ToyConfig, seed: int,
        losses=generative.LOSS_NAMES) -> list[dict]:
  """One row per loss (and one for the EDM teacher when 'distill' runs)."""
  rows = []
  teacher = None
  if 'distill' in losses:
    start = time.perf_counter()
    teacher = train_edm(config, seed)
    rows.append({'loss': 'edm (dpm-solver++ 10)', 'seed': seed,
                 'train_s': time.perf_counter() - start,
                 **mode_fractions(dpm_samples(*teacher, config, seed),
                                  config.radius)})
  for name in losses:
    start = time.perf_counter()
    model, params = train_consistency(name, config, seed, teacher)
    rows.append({'loss': name, 'seed': seed,
                 'train_s': time.perf_counter() - start,
                 **mode_fractions(onestep_samples(model, params, config,
                                                  seed), config.radius)})
  return rows


def _table(rows) -> str:
  lines = [f'{"loss":24s} {"seed":>4s} {"mode A %":>9s} {"mode B %":>9s} '
           f'{"neither %":>9s} {"mode-avg %":>10s} {"train s":>8s}']
  for r in rows:
    lines.append(f'{r["loss"]:24s} {r["seed"]:4d} {100 * r["mode_a"]:9.1f} '
                 f'{100 * r["mode_b"]:9.1f} {100 * r["neither"]:9.1f} '
                 f'{100 * r["mode_average"]:10.1f} {r["train_s"]:8.1f}')
  return '\n'.join(lines)


def main():
  parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
  parser.add_argument('--steps', type=int, default=2000,
                      help='Adam steps per model, teacher included (the test: '
                      '1500, teacher 1000)')
  parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
  parser.add_argument('--time-scale', type=float, default=None,
                      help='time feature scale of the consistency models '
                      '(default: the schedule\'s 250; try 0.25)')
  parser.add_argument('--out', default=str(RESULTS / 'consistency_toy.json'))
  args = parser.parse_args()
  config = ToyConfig(steps=args.steps, teacher_steps=args.steps,
                     time_scale=args.time_scale)
  rows = [row for seed in args.seeds for row in run(config, seed)]
  print(_table(rows))
  write_results(args.out, {
      'config': dataclasses.asdict(config), 'modes': MODES.tolist(),
      'mode_std': MODE_STD, 'jax': jax.__version__, 'rows': rows})


if __name__ == '__main__':
  main()
