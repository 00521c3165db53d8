"""Does one badly scaled action dimension spoil EDM's other dimensions?

    .venv/bin/python benchmarks/edm_scale_toy.py [--steps 1500] [--seeds 0 1]

A conditional toy shaped like the planner's standardised targets
(docs/results/diffusion_diagnosis.md). Condition c ~ U(-1.5, 1.5)^3 and a
flag 'off' (probability 0.5, a state off the log), both given to the
network; targets (dx, dy, dyaw):
  dx   = 0.5 tanh(2 c0) + 0.03 e     (what closed loop needs precisely)
  dyaw = 0.3 c1 + 0.03 e
  dy   = 0.1 c0 + 0.03 e on the log, `dy_scale` c2 off it (the correction
         labels: the planner's off-log dy is 12-16 sigma_data, std ~6).
An EDM denoiser (`generative.edm_denoiser` / `edm_loss`, sigma_data 0.5,
the default noise levels) on a small MLP is trained with the trainer's
optimiser shape (global-norm clip 1, Adam, cosine), then DPM-Solver++(2M)
10 steps draws 64 samples for each of 64 conditions. Rows:
  * dy_scale 0.5 (every dimension at sigma_data), 3 and 10;
  * dy_scale 10 with the noise feature 250 ln sigma instead of 0.25 ln sigma;
  * dy_scale 10 with a per-dimension sigma_data (each dimension's own std;
    an experiment of this file, not an option of the library);
  * dy_scale 10 with dy companded, trained on 0.5 asinh(dy / 0.5) and
    sampled through its inverse (small steps unchanged, corrections
    compressed to a few sigma_data; also only an experiment here).
Reported: the median gradient norm over the last third of training, dx's
error of the per-condition sample mean and its spread (std over the 64
draws; the data's is 0.03), the on-log dy error (of the mean) and the
off-log dy error (of the median over draws; dy there is up to 15). Writes
benchmarks/results/edm_scale_toy.json. About 20 s a row on 2 shared cores.
"""

from __future__ import annotations

import argparse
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
from cplanner_jax.models.timestep import sinusoidal_embedding  # noqa: E402

SIGMA_DATA = 0.5
NOISE = 0.03
# (name, dy_scale, c_noise_scale, per-dimension sigma_data, asinh dy)
ROWS = (('balanced', 0.5, 0.25, False, False),
        ('dy x3', 3.0, 0.25, False, False),
        ('dy x10', 10.0, 0.25, False, False),
        ('dy x10, 250 ln sigma', 10.0, 250.0, False, False),
        ('dy x10, per-dim sigma_data', 10.0, 0.25, True, False),
        ('dy x10, asinh dy', 10.0, 0.25, False, True))


def compand(dy):
  """The asinh row's encoding of dy: identity near 0, log-like beyond."""
  return SIGMA_DATA * jnp.arcsinh(dy / SIGMA_DATA)


def expand(encoded):
  """The inverse of `compand`."""
  return SIGMA_DATA * np.sinh(encoded / SIGMA_DATA)


def sample_data(key, n: int, dy_scale: float, asinh: bool = False):
  """(condition [n, 4], targets [n, 3], off-log flag [n]); dy companded
  when `asinh`."""
  k_c, k_off, k_e = jax.random.split(key, 3)
  c = jax.random.uniform(k_c, (n, 3), minval=-1.5, maxval=1.5)
  off = jax.random.bernoulli(k_off, 0.5, (n,))
  e = NOISE * jax.random.normal(k_e, (n, 3))
  dx = 0.5 * jnp.tanh(2 * c[:, 0]) + e[:, 0]
  dy = jnp.where(off, dy_scale * c[:, 2], 0.1 * c[:, 0] + e[:, 1])
  dyaw = 0.3 * c[:, 1] + e[:, 2]
  if asinh:
    dy = compand(dy)
  condition = jnp.concatenate([c, off[:, None].astype(jnp.float32)], -1)
  return condition, jnp.stack([dx, dy, dyaw], -1), off


class ToyNet(nn.Module):
  """`net(x_scaled [n, 3], t_input [n], condition [n, 4]) -> [n, 3]`."""

  hidden: int = 128

  @nn.compact
  def __call__(self, x, t_input, condition):
    emb = sinusoidal_embedding(t_input, 128, 10000.0)
    h = (nn.Dense(self.hidden)(nn.silu(nn.Dense(self.hidden)(emb))) +
         nn.Dense(self.hidden)(condition) + nn.Dense(self.hidden)(x))
    for _ in range(3):
      h = h + nn.Dense(self.hidden)(nn.silu(nn.LayerNorm()(h)))
    return nn.Dense(3)(nn.silu(h))


def make_denoiser(model, params, condition, c_noise_scale, per_dim_sd):
  net = lambda x, t_input: model.apply(params, x, t_input, condition)
  if per_dim_sd is None:
    return lambda x, s: generative.edm_denoiser(net, x, s, SIGMA_DATA,
                                                c_noise_scale)

  def denoise(x, sigma):  # EDM's scalings with a [3] sigma_data
    s = jnp.broadcast_to(sigma, x.shape[:-1])[..., None]
    norm = jnp.sqrt(s ** 2 + per_dim_sd ** 2)
    out = net(x / norm, c_noise_scale * jnp.log(s[..., 0]))
    return per_dim_sd ** 2 / norm ** 2 * x + s * per_dim_sd / norm * out
  return denoise


def run_row(dy_scale, c_noise_scale, per_dim, asinh, seed, steps):
  edm = generative.EDMConfig(c_noise_scale=c_noise_scale)
  per_dim_sd = None
  if per_dim:
    _, a, _ = sample_data(jax.random.key(123), 100_000, dy_scale, asinh)
    per_dim_sd = jnp.asarray(np.asarray(a).std(0), jnp.float32)
  model = ToyNet()
  params = model.init(jax.random.key(seed), jnp.zeros((1, 3)),
                      jnp.zeros((1,)), jnp.zeros((1, 4)))

  def loss(params, key):
    k_data, k_loss = jax.random.split(key)
    condition, a, _ = sample_data(k_data, 256, dy_scale, asinh)
    denoise = make_denoiser(model, params, condition, c_noise_scale,
                            per_dim_sd)
    if per_dim_sd is None:
      return generative.edm_loss(denoise, a, k_loss, edm)[0]
    k_sigma, k_z = jax.random.split(k_loss)
    sigma = generative.training_sigmas(k_sigma, a.shape[:-1], edm)[:, None]
    x = a + sigma * jax.random.normal(k_z, a.shape)
    weight = (sigma ** 2 + per_dim_sd ** 2) / (sigma * per_dim_sd) ** 2
    return jnp.mean(weight * (denoise(x, sigma[:, 0]) - a) ** 2)

  opt = optax.chain(optax.clip_by_global_norm(1.0),
                    optax.adam(optax.cosine_decay_schedule(1e-3, steps)))
  data_key = jax.random.key(1 + 100 * seed)

  @jax.jit
  def chunk(state, start):
    def step(carry, k):
      params, opt_state, ema = carry
      grads = jax.grad(loss)(params, jax.random.fold_in(data_key, k))
      updates, opt_state = opt.update(grads, opt_state, params)
      params = optax.apply_updates(params, updates)
      ema = jax.tree.map(lambda e, p: 0.99 * e + 0.01 * p, ema, params)
      return (params, opt_state, ema), optax.tree.norm(grads)
    return jax.lax.scan(step, state, start + jnp.arange(100))

  state, norms = (params, opt.init(params), params), []
  for start in range(0, steps, 100):
    state, g = chunk(state, start)
    norms.append(np.asarray(g))
  norms = np.concatenate(norms)
  condition, _, off = sample_data(jax.random.key(7), 64, dy_scale)
  repeated = jnp.repeat(condition, 64, 0)
  samples = jax.jit(lambda p, k: generative.sample_dpm_solver(
      make_denoiser(model, p, repeated, c_noise_scale, per_dim_sd), k,
      (64 * 64, 3), generative.DPMSolverConfig()))(state[2],
                                                    jax.random.key(9))
  samples = np.array(samples).reshape(64, 64, 3)
  if asinh:
    samples[..., 1] = expand(samples[..., 1])
  c0, c2 = np.asarray(condition[:, 0]), np.asarray(condition[:, 2])
  off = np.asarray(off)
  on = ~off
  return {
      'grad_norm_median': float(np.median(norms[-steps // 3:])),
      'dx_error': float(np.abs(samples[..., 0].mean(1) -
                               0.5 * np.tanh(2 * c0)).mean()),
      'dx_spread': float(samples[..., 0].std(1).mean()),
      'on_log_dy_error': float(np.abs(samples[on, :, 1].mean(1) -
                                      0.1 * c0[on]).mean()),
      'off_log_dy_error': float(np.abs(np.median(samples[off, :, 1], 1) -
                                       dy_scale * c2[off]).mean())}


def main(argv=None):
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument('--steps', type=int, default=1500)
  parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1])
  parser.add_argument('--out', default=str(
      pathlib.Path(__file__).resolve().parent / 'results' /
      'edm_scale_toy.json'))
  args = parser.parse_args(argv)
  rows = []
  print('| row | seed | grad norm (median) | dx error | dx spread (data '
        f'{NOISE}) | on-log dy error | off-log dy error |\n'
        '|---|---|---|---|---|---|---|')
  for name, dy_scale, c_noise_scale, per_dim, asinh in ROWS:
    for seed in args.seeds:
      start = time.time()
      row = {'row': name, 'seed': seed, 'dy_scale': dy_scale,
             'c_noise_scale': c_noise_scale, 'per_dim_sigma_data': per_dim,
             'asinh_dy': asinh,
             **run_row(dy_scale, c_noise_scale, per_dim, asinh, seed,
                       args.steps),
             'seconds': round(time.time() - start, 1)}
      rows.append(row)
      print(f"| {name} | {seed} | {row['grad_norm_median']:.2f} | "
            f"{row['dx_error']:.4f} | {row['dx_spread']:.4f} | "
            f"{row['on_log_dy_error']:.4f} | {row['off_log_dy_error']:.3f} |",
            flush=True)
  write_results(args.out, {'steps': args.steps, 'jax': jax.__version__,
                           'rows': rows})


if __name__ == '__main__':
  main()
