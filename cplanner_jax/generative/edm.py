"""The EDM diffusion decoder (Karras et al. 2022): denoiser, loss, ODE step.

A network is `net(x_scaled [..., D], c_noise [...]) -> [..., D]`; a
denoiser is `denoiser(x [..., D], sigma [...]) -> x0 estimate [..., D]`,
normally `lambda x, s: edm_denoiser(net, x, s, sigma_data)` closed over the
parameters. The probability-flow ODE is dx/dsigma = (x - D(x, sigma)) /
sigma (alpha = 1).
"""

from __future__ import annotations

import math
from typing import Callable

import jax
import jax.numpy as jnp

from cplanner_jax.generative import _util
from cplanner_jax.generative.config import EDMConfig

Net = Callable[[jax.Array, jax.Array], jax.Array]
Denoiser = Callable[[jax.Array, jax.Array], jax.Array]

# EDM's noise feature: c_noise = 0.25 ln sigma.
C_NOISE_SCALE = EDMConfig().c_noise_scale


def edm_scalings(sigma: jax.Array, sigma_data: float):
  """EDM preconditioning at sigma ([...]).

  Returns:
    (c_skip, c_out, c_in), each [...] float32:
    c_skip = sd^2 / (sigma^2 + sd^2), c_out = sigma sd / sqrt(sigma^2 +
    sd^2), c_in = 1 / sqrt(sigma^2 + sd^2).
  """
  sigma = jnp.asarray(sigma, jnp.float32)
  sd2 = sigma_data ** 2
  norm = jnp.sqrt(sigma ** 2 + sd2)
  return sd2 / (sigma ** 2 + sd2), sigma * sigma_data / norm, 1.0 / norm


def edm_denoiser(net: Net, x: jax.Array, sigma: jax.Array, sigma_data: float,
                 c_noise_scale: float = C_NOISE_SCALE) -> jax.Array:
  """D(x, sigma) = c_skip x + c_out net(c_in x, c_noise), c_noise = 0.25 ln s.

  Args:
    net: the network, `net(x_scaled [..., D], c_noise [...]) -> [..., D]`.
    x: [..., D] noisy input.
    sigma: [] or [...] noise level(s), > 0.
    sigma_data: preconditioning data standard deviation.
    c_noise_scale: c_noise = c_noise_scale * ln sigma.

  Returns:
    [..., D] the x0 estimate, x's dtype.
  """
  sigma = _util.per_sample(sigma, x)
  c_skip, c_out, c_in = edm_scalings(sigma, sigma_data)
  out = net(c_in[..., None] * x, c_noise_scale * jnp.log(sigma))
  return (c_skip[..., None] * x + c_out[..., None] * out).astype(x.dtype)


def training_sigmas(rng: jax.Array, shape: tuple[int, ...],
                    config: EDMConfig) -> jax.Array:
  """EDM's training noise levels, `[*shape]` float32: ln sigma ~ N(P_mean,
  P_std^2), except a share `config.log_uniform_share` drawn uniform in
  ln sigma over [sigma_min, sigma_max], the range the sampler queries
  (the lognormal alone leaves its top decade almost untrained). With a
  share of 0 they are EDM's draws, bit for bit (the mixture's own uniforms
  come from keys folded off `rng`)."""
  sigma = jnp.exp(config.p_mean + config.p_std *
                  jax.random.normal(rng, shape, jnp.float32))
  share = config.log_uniform_share
  if share == 0:
    return sigma
  lo, hi = math.log(config.sigma_min), math.log(config.sigma_max)
  log_uniform = jnp.exp(jax.random.uniform(
      jax.random.fold_in(rng, 1), shape, jnp.float32, lo, hi))
  # exp(ln sigma_max) rounds past sigma_max by an ulp at most.
  log_uniform = jnp.clip(log_uniform, config.sigma_min, config.sigma_max)
  pick = jax.random.uniform(jax.random.fold_in(rng, 2), shape) < share
  return jnp.where(pick, log_uniform, sigma)


def edm_loss(denoiser: Denoiser, a: jax.Array, rng: jax.Array,
             config: EDMConfig, mask: jax.Array | None = None):
  """EDM training loss: sigma from `training_sigmas`, weighted L2.

  loss = mean over unmasked entries of lambda(sigma) (D(a + sigma z, sigma)
  - a)^2, lambda = (sigma^2 + sd^2) / (sigma sd)^2 (unit loss weight at
  every sigma under the EDM preconditioning).

  Args:
    denoiser: `denoiser(x, sigma)` closed over the trained parameters.
    a: [..., D] clean data (a flattened action chunk, `[B, D]`).
    rng: PRNG key.
    config: the noise levels' law and sigma_data.
    mask: None, [..., D] or [...]; 0 entries contribute nothing.

  Returns:
    (loss [], aux): aux = {'mean_sigma': []}.
  """
  k_sigma, k_z = jax.random.split(rng)
  sigma = training_sigmas(k_sigma, a.shape[:-1], config)
  z = jax.random.normal(k_z, a.shape, jnp.float32)
  x = a + sigma[..., None] * z
  sd = config.sigma_data
  weight = (sigma ** 2 + sd ** 2) / (sigma * sd) ** 2
  err = weight[..., None] * (denoiser(x, sigma) - a) ** 2
  loss = _util.mean_over(err, _util.entry_mask(mask, a))
  return loss, {'mean_sigma': jnp.mean(sigma)}


def ode_step(denoiser: Denoiser, x: jax.Array, t_from: jax.Array,
             t_to: jax.Array, solver: str = 'heun') -> jax.Array:
  """One probability-flow ODE step from t_from to t_to (both > 0).

  'euler': x + (t_to - t_from) d(x, t_from), d = (x - D(x, t)) / t.
  'heun': EDM's second-order step, the Euler step corrected by the slope at
  its end point (two denoiser calls).

  Args:
    x: [..., D] at t_from.
    t_from, t_to: [] or [...].

  Returns:
    [..., D] at t_to.
  """
  t_from = _util.per_sample(t_from, x)
  t_to = _util.per_sample(t_to, x)
  dt = (t_to - t_from)[..., None]
  slope = (x - denoiser(x, t_from)) / t_from[..., None]
  euler = x + dt * slope
  if solver == 'euler':
    return euler
  if solver != 'heun':
    raise ValueError(f"ode_step: solver={solver!r}, expected 'heun' or "
                     "'euler'")
  slope_end = (euler - denoiser(euler, t_to)) / t_to[..., None]
  return x + dt * 0.5 * (slope + slope_end)
