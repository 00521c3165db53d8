"""One encoding serves many decoder calls: candidate axes, an unbatched
observation, the dropout switch and input checks."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import models_helpers as lib
from cplanner_jax.models import Planner

WIDTH = 32
A = 3 * lib.HORIZON


@pytest.fixture(scope='module')
def consistency():
  _, encode, decode = lib.tiny('consistency')
  params = lib.perturb(lib.params('consistency'), 1)
  return params, encode, decode


def test_candidates_share_one_encoding(consistency):
  """Candidate axes after the batch axes equal a per-candidate call with the
  encoding broadcast (the scene's keys and values are projected once)."""
  params, encode, decode = consistency
  encoding = encode(params, lib.random_observation(2, (2,)))
  x = jax.random.normal(jax.random.key(3), (2, 5, A))
  t = jax.random.normal(jax.random.key(4), (2, 5))
  shared = decode(params, encoding, x, t)
  assert shared.shape == (2, 5, A)
  broadcast = jax.tree.map(
      lambda a: jnp.broadcast_to(a[:, None], (2, 5) + a.shape[1:]), encoding)
  np.testing.assert_allclose(shared, decode(params, broadcast, x, t),
                             rtol=1e-5, atol=1e-6)
  # Candidates are independent: candidate 0 alone gives the same output.
  np.testing.assert_allclose(shared[:, 0],
                             decode(params, encoding, x[:, 0], t[:, 0]),
                             rtol=1e-5, atol=1e-6)
  # Two candidate axes, and a scalar time broadcast to every sample.
  out = decode(params, encoding, x.reshape(2, 5, 1, A), 1.5)
  assert out.shape == (2, 5, 1, A)
  np.testing.assert_allclose(
      out[:, :, 0], decode(params, encoding, x, jnp.full((2, 5), 1.5)),
      rtol=1e-5, atol=1e-6)


def test_unbatched_observation(consistency):
  params, encode, decode = consistency
  observation = jax.tree.map(lambda a: a[0], lib.random_observation(1))
  encoding = encode(params, observation)
  assert encoding.tokens.shape == (1 + lib.NUM_TOKENS, WIDTH)
  assert encoding.cls.shape == (WIDTH,)
  assert decode(params, encoding, jnp.ones(A), 0.5).shape == (A,)


def test_decoder_rejects_a_wrong_action_size(consistency):
  params, encode, decode = consistency
  encoding = encode(params, lib.random_observation(0))
  with pytest.raises(ValueError, match='x_scaled'):
    decode(params, encoding, jnp.ones((2, A + 1)), jnp.ones(2))
  with pytest.raises(ValueError, match='x_scaled'):
    decode(params, encoding, jnp.ones((3, A)), jnp.ones(3))


def test_wrong_method_for_the_kind_is_an_error(consistency):
  params, encode, _ = consistency
  planner = lib.tiny('consistency')[0]
  encoding = encode(params, lib.random_observation(0))
  with pytest.raises(ValueError, match='regress is for kinds'):
    planner.apply({'params': params}, encoding, method=Planner.regress)


def test_dropout_only_when_not_deterministic(consistency):
  params, _, _ = consistency
  planner = lib.tiny('consistency')[0]
  encode = lib.JIT(
      lambda o, rng: planner.apply({'params': params}, o, False,
                                   method=Planner.encode,
                                   rngs={'dropout': rng}))
  deterministic = lib.tiny('consistency')[1]
  observation = lib.random_observation(5)
  reference = deterministic(params, observation)
  dropped = encode(observation, jax.random.key(1))
  assert not np.allclose(dropped.cls, reference.cls)
  # Dropout never un-masks: padded rows stay zero.
  full_mask = np.asarray(dropped.mask)
  assert np.all(np.asarray(dropped.tokens)[~full_mask] == 0)
  with pytest.raises(Exception, match='dropout'):
    planner.apply({'params': params}, observation, False,
                  method=Planner.encode)
