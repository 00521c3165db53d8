"""DPM-Solver++(2M) against the exact probability-flow ODE of a Gaussian.

For data N(mu, s^2 I) with s = sigma_data = 0.5 the ideal denoiser and the
ODE solution are closed-form (`gaussian_helpers`). The relative error is
||x_hat(0) - x(0)|| / ||x(0) - mu||: relative to the part of the sample the
solver has to get right (mu alone is reproduced by any grid). Measured here:
  logSNR  5: 0.084  10: 0.040  20: 0.017  40: 0.0045
  Karras  5: 0.135  10: 0.159  20: 0.049  40: 0.010
(docs/CONSISTENCY.md quotes 0.04 logSNR / 0.16 Karras at 10 steps.) The Karras
grid is not monotone from 5 to 10 steps: at 5 its points happen to fall
kindly for this Gaussian, so only 10 -> 20 -> 40 is asserted for it.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gaussian_helpers
from cplanner_jax import generative

S = 0.5
DIM = 64
MU = 0.3 * jnp.sin(jnp.arange(DIM, dtype=jnp.float32))
X_T = 80.0 * jax.random.normal(jax.random.PRNGKey(0), (256, DIM))
EXACT = gaussian_helpers.ode_solution(MU, S, X_T, 80.0, 0.0)
DENOISER = gaussian_helpers.denoiser(MU, S)


def _relative_error(num_steps: int, grid: str) -> float:
  config = generative.DPMSolverConfig(num_steps=num_steps, grid=grid)
  solve = jax.jit(lambda x, sigmas: generative.dpm_solver_2m(
      DENOISER, x, sigmas))
  out = solve(X_T, generative.dpm_sigmas(config))
  return float(jnp.linalg.norm(out - EXACT) / jnp.linalg.norm(EXACT - MU))


def test_logsnr_grid_converges_and_is_accurate_at_10_steps():
  errors = [_relative_error(n, 'logsnr') for n in (5, 10, 20, 40)]
  print('logsnr relative errors at 5/10/20/40 steps:', errors)
  assert errors[1] < 0.06, errors
  assert errors == sorted(errors, reverse=True) and len(set(errors)) == 4
  assert errors[3] < 0.01


def test_karras_grid_is_worse_at_10_steps():
  errors = [_relative_error(n, 'karras') for n in (5, 10, 20, 40)]
  print('karras relative errors at 5/10/20/40 steps:', errors)
  assert errors[1] < 0.2, errors
  assert errors[1] > errors[2] > errors[3]
  assert errors[1] > 2 * _relative_error(10, 'logsnr')


def test_a_single_step_to_zero_returns_the_denoiser_output():
  out = generative.dpm_solver_2m(DENOISER, X_T, jnp.array([80.0, 0.0]))
  np.testing.assert_allclose(out, DENOISER(X_T, jnp.full((256,), 80.0)),
                             rtol=1e-6)


def test_sampling_reproduces_the_data_distribution():
  config = generative.DPMSolverConfig()
  samples = jax.jit(lambda key: generative.sample_dpm_solver(
      DENOISER, key, (4, 1024, DIM), config))(jax.random.PRNGKey(1))
  assert samples.shape == (4, 1024, DIM) and samples.dtype == jnp.float32
  flat = samples.reshape(-1, DIM)
  np.testing.assert_allclose(flat.mean(0), MU, atol=0.03)
  np.testing.assert_allclose(flat.std(0), S, rtol=0.06)


def test_ode_step_matches_the_exact_flow():
  # One step 1.1 -> 1.0: Euler's local error is O(h^2), Heun's O(h^3).
  x = gaussian_helpers.ode_solution(MU, S, X_T, 80.0, 1.1)
  exact = gaussian_helpers.ode_solution(MU, S, x, 1.1, 1.0)
  errors = {}
  for solver in ('euler', 'heun'):
    out = generative.ode_step(DENOISER, x, 1.1, 1.0, solver)
    errors[solver] = float(jnp.linalg.norm(out - exact) /
                           jnp.linalg.norm(exact - MU))
  print('one-step relative errors', errors)
  assert errors['euler'] < 1e-3 and errors['heun'] < 1e-4
  assert errors['heun'] < errors['euler'] / 5
  with pytest.raises(ValueError, match="solver='rk4'"):
    generative.ode_step(DENOISER, x, 1.1, 1.0, 'rk4')
