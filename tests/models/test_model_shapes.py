"""Output shapes of every planner kind (tiny config): batch 2, and batch 2
with an extra leading dim."""

import jax.numpy as jnp
import pytest

import models_helpers as lib
from cplanner_jax.methods import KINDS

WIDTH = 32  # the tiny encoder and decoder width


@pytest.mark.parametrize('kind', KINDS)
@pytest.mark.parametrize('batch', [(2,), (2, 3)])
def test_shapes(kind, batch):
  planner, encode, decode = lib.tiny(kind)
  params = lib.params(kind)
  observation = lib.random_observation(0, batch)
  encoding = encode(params, observation)
  assert encoding.tokens.shape == batch + (1 + lib.NUM_TOKENS, WIDTH)
  assert encoding.mask.shape == batch + (1 + lib.NUM_TOKENS,)
  assert encoding.mask.dtype == bool and bool(jnp.all(encoding.mask[..., 0]))
  assert encoding.cls.shape == batch + (WIDTH,)
  assert encoding.route_feature.shape == batch + (WIDTH,)
  a = 3 * lib.HORIZON
  assert planner.action_space.dim == a
  if kind in lib.GENERATIVE:
    out = decode(params, encoding, jnp.ones(batch + (a,)), jnp.ones(batch))
  else:
    out = decode(params, encoding)
  assert out.shape == batch + (a,) and out.dtype == jnp.float32
  assert bool(jnp.all(jnp.isfinite(out)))
