"""A fresh decoder network is exactly zero (so the consistency output of a
fresh decoder is exactly c_skip(t) x)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import models_helpers as lib
from cplanner_jax import generative
from cplanner_jax.planning import policy as policy_lib


@pytest.mark.parametrize('kind,horizon', [('consistency', 1),
                                          ('consistency', lib.HORIZON),
                                          ('diffusion', lib.HORIZON)])
def test_fresh_decoder_network_is_zero_so_output_is_c_skip_x(kind, horizon):
  """F == 0 exactly at init, for any input: the generative output
  `c_skip(t) x + c_out(t) F` is then exactly `c_skip(t) x`."""
  _, encode, decode = lib.tiny(kind, horizon)
  params = lib.params(kind, horizon)
  encoding = encode(params, lib.random_observation(6, (2,)))
  x = 3.0 * jax.random.normal(jax.random.key(6), (2, 4, 3 * horizon))
  t = 100.0 * jax.random.normal(jax.random.key(7), (2, 4))
  out = decode(params, encoding, x, t)
  np.testing.assert_array_equal(out, np.zeros(out.shape, np.float32))
  # ... and it is the zero-initialised layers that make it so.
  out = decode(lib.perturb(params, 8), encoding, x, t)
  assert float(jnp.max(jnp.abs(out))) > 1e-3


@pytest.mark.parametrize('kind', lib.GENERATIVE)
def test_a_fresh_planner_outputs_c_skip_x_through_its_generative_function(
    kind):
  """Through the planner's own consistency function (or EDM denoiser), a
  fresh decoder gives exactly `c_skip(t) x`, c_skip written out here:
  consistency sd^2 / ((t - eps)^2 + sd^2), EDM sd^2 / (sigma^2 + sd^2)."""
  planner, encode, _ = lib.tiny(kind)
  params = lib.params(kind)
  encoding = encode(params, lib.random_observation(6, (2,)))
  x = 3.0 * jax.random.normal(jax.random.key(6), (2, 4, 3 * lib.HORIZON))
  gen = generative.GenerativeConfig()
  if kind == 'consistency':
    schedule = gen.consistency.schedule
    t = jnp.exp(jax.random.uniform(jax.random.key(7), (2, 4),
                                   minval=np.log(schedule.eps),
                                   maxval=np.log(schedule.t_max)))
    c_skip = schedule.sigma_data ** 2 / (
        (t - schedule.eps) ** 2 + schedule.sigma_data ** 2)
    make = lambda p, enc: policy_lib.consistency_fn(planner, p, enc,
                                                    schedule)
  else:
    t = jnp.exp(jax.random.uniform(jax.random.key(7), (2, 4),
                                   minval=np.log(0.002),
                                   maxval=np.log(80.0)))
    c_skip = gen.edm.sigma_data ** 2 / (t ** 2 + gen.edm.sigma_data ** 2)
    make = lambda p, enc: policy_lib.denoiser_fn(planner, p, enc, gen.edm)
  out = lib.JIT(lambda p, enc, x, t: make(p, enc)(x, t))
  np.testing.assert_allclose(out(params, encoding, x, t),
                             c_skip[..., None] * x, rtol=1e-6, atol=1e-6)
  # The skip factor spans its range here (near 1 at small t, near 0 at
  # large), and trained weights add the network's part on top.
  assert float(c_skip.min()) < 0.01 and float(c_skip.max()) > 0.5
  perturbed = lib.perturb(params, 8)
  assert float(jnp.max(jnp.abs(out(perturbed, encoding, x, t) -
                               c_skip[..., None] * x))) > 1e-3
