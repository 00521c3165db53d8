"""`encoder.max_tokens`: the nearest valid tokens in a fixed buffer; the
planner's outputs are unchanged when no valid token is dropped."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import models_helpers as lib
from cplanner_jax.models import Planner, make_planner
from cplanner_jax.models import token_budget
from cplanner_jax.tokenize import tokens as tokens_lib


def _observation(seed=3):
  # 40 % of the slots masked: about 113 valid of 188.
  return lib.random_observation(seed, batch_shape=(2,))


def test_no_budget_and_large_budgets_keep_the_observation():
  obs = _observation()
  assert token_budget.apply_token_budget(obs, -1) is obs
  assert token_budget.apply_token_budget(obs, 188) is obs
  with pytest.raises(ValueError, match='max_tokens'):
    token_budget.apply_token_budget(obs, 0)


def test_kept_tokens_are_the_nearest_valid_ones_in_their_order():
  obs = _observation()
  budget = 30
  cut = token_budget.apply_token_budget(obs, budget)
  assert cut.tokens.shape == (2, budget, 6)
  raw, _ = tokens_lib.raw_tokens(obs)
  distance = np.hypot(raw[..., 0], raw[..., 1])
  for b in range(2):
    valid = np.flatnonzero(np.asarray(obs.mask[b]))
    nearest = valid[np.argsort(distance[b, valid], kind='stable')[:budget]]
    expected = np.sort(nearest)
    np.testing.assert_array_equal(cut.tokens[b], obs.tokens[b, expected])
    np.testing.assert_array_equal(cut.types[b], obs.types[b, expected])
    assert bool(jnp.all(cut.mask[b]))


@pytest.mark.parametrize('kind', ['consistency', 'mlp'])
def test_outputs_are_the_same_when_no_valid_token_is_dropped(kind):
  obs = _observation()
  num_valid = int(jnp.max(token_budget.count_valid_tokens(obs)))
  assert num_valid < 188
  params = lib.perturb(lib.params(kind), seed=1)
  config = lib.tiny_config(kind, lib.HORIZON)
  outputs = []
  for budget in (-1, num_valid, num_valid + 5):
    config.encoder.max_tokens = budget
    planner = make_planner(config)
    encoding = lib.JIT(lambda p, o, planner=planner: planner.apply(
        {'params': p}, o, method=Planner.encode))(params, obs)
    if kind == 'consistency':
      x = jnp.linspace(-1, 1, 2 * planner.action_space.dim).reshape(2, -1)
      out = lib.JIT(lambda p, e, x, planner=planner: planner.apply(
          {'params': p}, e, x, jnp.full((2,), 3.0),
          method=Planner.decode_network))(params, encoding, x)
    else:
      out = lib.JIT(lambda p, e, planner=planner: planner.apply(
          {'params': p}, e, method=Planner.regress))(params, encoding)
    outputs.append((encoding.cls, encoding.route_feature, out))
  for other in outputs[1:]:
    for got, ref in zip(other, outputs[0]):
      # Only the number of padding slots differs: sums over exact zeros in
      # another grouping, so equal to float32 rounding.
      np.testing.assert_allclose(got, ref, rtol=1e-5, atol=1e-5)
  assert not np.allclose(outputs[0][2], 0.0)
