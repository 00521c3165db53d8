"""The losses train where the samplers query: the share of consistency
samples at t = T, and EDM noise levels up to sigma_max (100k draws each).

Each share is read through the loss itself: the 'network' returns the clean
action plus an indicator of the queried time (scaled so the loss weight
cancels), so the loss is the indicator's mean over the draws.
"""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cplanner_jax import generative
from cplanner_jax.configs import generative as generative_config

DRAWS = 100_000
# Binomial standard error at 100k draws is at most 0.0016; 0.008 is 5 of
# them, while the shares told apart below differ by 0.05 or more.
TOLERANCE = 0.008


def _recon_share_at_t_max(config: generative.ConsistencyConfig) -> float:
  t_max = config.schedule.t_max
  # f - a = 1 where t = T, 0 elsewhere: the L1 loss is the share at T.
  student = lambda x, t: jnp.zeros_like(x) + (t == t_max)[..., None]
  a = jnp.zeros((DRAWS, 1))
  loss, _ = jax.jit(lambda rng: generative.recon_loss(
      student, None, a, rng, step=0, config=config))(jax.random.PRNGKey(3))
  return float(loss)


def test_default_recon_puts_the_configured_share_at_t_max():
  config = generative.from_config(generative_config.get_config())
  share = config.consistency.recon.t_max_share
  assert share == 0.5  # the default the config states
  n = config.consistency.schedule.num_steps
  # The uniform draws over t_1 .. t_{N-1} land on T too.
  expected = share + (1 - share) / (n - 1)
  assert abs(_recon_share_at_t_max(config.consistency) - expected) < TOLERANCE


@pytest.mark.parametrize('share', [0.0, 0.2])
def test_recon_share_at_t_max_follows_the_config(share):
  config = generative.ConsistencyConfig(
      recon=generative.ReconConfig(t_max_share=share))
  expected = share + (1 - share) / (config.schedule.num_steps - 1)
  assert abs(_recon_share_at_t_max(config) - expected) < TOLERANCE


def test_recon_share_zero_is_the_papers_draw_bit_for_bit():
  config = generative.ConsistencyConfig(
      recon=generative.ReconConfig(t_max_share=0.0))
  a = jnp.zeros((1000, 3))
  rng = jax.random.PRNGKey(0)
  boundaries = generative.karras_boundaries(config.schedule)
  n = jax.random.randint(rng, (1000,), 0, config.schedule.num_steps - 1)
  np.testing.assert_array_equal(generative.recon_times(rng, a, config),
                                boundaries[n + 1])


def _edm_share(config: generative.EDMConfig, lo: float, hi: float) -> float:
  sd = config.sigma_data

  def denoiser(x, sigma):
    # weight (D - a)^2 = 1 where lo < sigma <= hi, else 0.
    weight = (sigma ** 2 + sd ** 2) / (sigma * sd) ** 2
    inside = (sigma > lo) & (sigma <= hi)
    return jnp.zeros_like(x) + (inside / jnp.sqrt(weight))[..., None]

  a = jnp.zeros((DRAWS, 1))
  loss, _ = jax.jit(lambda rng: generative.edm_loss(
      denoiser, a, rng, config))(jax.random.PRNGKey(4))
  return float(loss)


def _expected_edm_share(config: generative.EDMConfig, lo: float,
                        hi: float) -> float:
  cdf = lambda s: 0.5 * (1 + math.erf(
      (math.log(s) - config.p_mean) / (config.p_std * math.sqrt(2))))
  in_lognormal = cdf(hi) - cdf(lo)
  log_lo, log_hi = math.log(config.sigma_min), math.log(config.sigma_max)
  clip = lambda v: min(max(v, log_lo), log_hi)
  in_uniform = (clip(math.log(hi)) - clip(math.log(lo))) / (log_hi - log_lo)
  share = config.log_uniform_share
  return share * in_uniform + (1 - share) * in_lognormal


def test_default_edm_noise_levels_cover_the_solvers_sigmas():
  config = generative.from_config(generative_config.get_config())
  edm = config.edm
  assert edm.log_uniform_share == 0.3
  assert (edm.sigma_min, edm.sigma_max) == (
      config.dpm_solver.sigma_min, config.dpm_solver.sigma_max)
  above_10 = _edm_share(edm, 10.0, math.inf)
  assert abs(above_10 - _expected_edm_share(edm, 10.0, math.inf)) < (
      TOLERANCE)
  # EDM's lognormal alone puts 0.2 % there; the default mixture ~6 %.
  assert above_10 > 0.05
  # Every interval of DPM-Solver-10's grid gets about 3 %.
  sigmas = np.asarray(generative.dpm_sigmas(config.dpm_solver))[:-1]
  for hi, lo in zip(sigmas[:-1], sigmas[1:]):
    share = _edm_share(edm, float(lo), float(hi))
    assert share > 0.025, (lo, hi, share)
    assert abs(share - _expected_edm_share(edm, float(lo), float(hi))) < (
        TOLERANCE)
  # Nothing beyond sigma_max.
  assert _edm_share(edm, edm.sigma_max, math.inf) == 0.0


def test_edm_share_zero_is_the_lognormal():
  edm = generative.EDMConfig(log_uniform_share=0.0)
  above_10 = _edm_share(edm, 10.0, math.inf)
  assert abs(above_10 - _expected_edm_share(edm, 10.0, math.inf)) < 0.001
  assert above_10 < 0.005
  rng = jax.random.PRNGKey(1)
  np.testing.assert_array_equal(
      generative.training_sigmas(rng, (100,), edm),
      jnp.exp(edm.p_mean + edm.p_std * jax.random.normal(rng, (100,))))


def test_shares_outside_zero_one_are_refused_naming_the_field():
  with pytest.raises(ValueError, match=r'config\.recon\.t_max_share'):
    generative.ReconConfig(t_max_share=1.5)
  with pytest.raises(ValueError, match=r'config\.edm\.log_uniform_share'):
    generative.EDMConfig(log_uniform_share=-0.1)
