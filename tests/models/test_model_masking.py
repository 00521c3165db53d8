"""Masked scene tokens and masked route points change no output."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import models_helpers as lib
from cplanner_jax.methods import KINDS
from cplanner_jax.tokenize.layouts import TokenType

A = 3 * lib.HORIZON


def _changed_at_masked(observation, seed: int):
  """New (large, some NaN) features and types at every masked token, padded
  (type 0) ones included, and new values (some NaN) at every masked route
  point."""
  rng = np.random.default_rng(seed)
  mask = np.asarray(observation.mask)
  noise = 1e3 * rng.normal(size=observation.tokens.shape)
  noise[..., 3, :] = np.nan  # token 3 of every sample is masked below
  tokens = np.where(mask[..., None], observation.tokens, noise)
  types = np.where(mask, observation.types,
                   rng.integers(0, TokenType.NUM_TYPES, mask.shape))
  route_mask = np.asarray(observation.route_mask)
  route_noise = 1e3 * rng.normal(size=observation.route.shape)
  route_noise[..., -1, :] = np.nan
  route = np.where(route_mask[..., None], observation.route, route_noise)
  return observation.replace(tokens=jnp.asarray(tokens, jnp.float32),
                             types=jnp.asarray(types, jnp.int32),
                             route=jnp.asarray(route, jnp.float32))


def _outputs(kind, params, observation, x, t):
  _, encode, decode = lib.tiny(kind)
  encoding = encode(params, observation)
  out = (decode(params, encoding, x, t) if kind in lib.GENERATIVE
         else decode(params, encoding))
  return encoding, out


@pytest.mark.parametrize('kind', KINDS)
def test_masked_tokens_and_route_points_change_nothing(kind):
  observation = lib.random_observation(10, (2, 3))
  observation = observation.replace(
      mask=observation.mask.at[..., 3].set(False))
  assert np.any(np.asarray(observation.types)[~np.asarray(observation.mask)]
                == TokenType.PADDING)
  params = lib.perturb(lib.params(kind), seed=7)
  x = jax.random.normal(jax.random.key(1), (2, 3, A))
  t = jax.random.normal(jax.random.key(2), (2, 3))
  encoding, out = _outputs(kind, params, observation, x, t)
  # Not vacuous: the perturbed decoder's output is not zero.
  assert float(jnp.max(jnp.abs(out))) > 1e-3

  changed = _changed_at_masked(observation, seed=11)
  encoding2, out2 = _outputs(kind, params, changed, x, t)
  # Exactly equal: masked values are replaced before any arithmetic.
  np.testing.assert_array_equal(encoding2.tokens, encoding.tokens)
  np.testing.assert_array_equal(encoding2.mask, encoding.mask)
  np.testing.assert_array_equal(encoding2.cls, encoding.cls)
  np.testing.assert_array_equal(encoding2.route_feature,
                                encoding.route_feature)
  np.testing.assert_array_equal(out2, out)
  # Masked rows of the scene embedding are zero.
  full_mask = np.asarray(encoding.mask)
  assert np.all(np.asarray(encoding.tokens)[~full_mask] == 0)

  # Control: one *valid* token or route point changed changes the output.
  valid_token = observation.replace(
      tokens=observation.tokens.at[..., 0, 0].add(1.0))
  _, out3 = _outputs(kind, params, valid_token, x, t)
  assert not np.allclose(out3, out)
  valid_point = observation.replace(
      route=observation.route.at[..., 0, 0].add(1.0))
  encoding4, out4 = _outputs(kind, params, valid_point, x, t)
  assert not np.allclose(encoding4.route_feature, encoding.route_feature)
  assert not np.allclose(out4, out)


def test_degenerate_masks_stay_finite():
  """An all-masked route pools to zeros; with every token masked the CLS
  alone keeps each attention softmax defined."""
  _, encode, decode = lib.tiny('consistency')
  params = lib.perturb(lib.params('consistency'), seed=2)
  observation = lib.random_observation(3)
  observation = observation.replace(
      mask=jnp.zeros_like(observation.mask),
      route_mask=jnp.zeros_like(observation.route_mask))
  encoding = encode(params, observation)
  out = decode(params, encoding, jnp.ones((2, A)), jnp.ones(2))
  for value in (encoding.cls, encoding.route_feature, out):
    assert bool(jnp.all(jnp.isfinite(value)))
