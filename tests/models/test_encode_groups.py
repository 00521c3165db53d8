"""Inference encodes large batches in groups (`Planner.encode`, for the CPU
cache): the grouped encoding equals the whole-batch one, and the demo
planner's actions do not change."""

import pathlib

import jax
import numpy as np
import pytest

import models_helpers
from cplanner_jax.models import Planner
from cplanner_jax.models import planner as planner_lib
from cplanner_jax.planning import PolicyConfig, checkpoint, make_policy

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _encodings(planner, params, observation):
  """`(grouped, whole batch)`: `Planner.encode` and the plain whole-batch
  encoder it groups, both deterministic."""
  grouped = jax.jit(lambda p, o: planner.apply(
      {'params': p}, o, method=Planner.encode))(params, observation)
  whole = jax.jit(lambda p, o: planner.apply(
      {'params': p}, o, True, method=Planner.encode_at_once))(params, observation)
  return grouped, whole


@pytest.mark.parametrize('batch_shape', [(1,), (4,), (7,), (3, 3)])
def test_grouped_encoding_equals_the_whole_batch(monkeypatch, batch_shape):
  planner = models_helpers.tiny('consistency')[0]
  params = models_helpers.perturb(models_helpers.params('consistency'), 1)
  # Groups of 2 observations: batches 4, 7 and 3 x 3 are encoded in
  # several groups (7 and 9 with a remainder).
  per_observation = planner_lib.ENCODE_GROUP_BYTES // (
      planner_lib.encode_group_size(planner.encoder, 188))
  monkeypatch.setattr(planner_lib, 'ENCODE_GROUP_BYTES', 2 * per_observation)
  assert planner_lib.encode_group_size(planner.encoder, 188) == 2
  observation = models_helpers.random_observation(3, batch_shape)
  grouped, whole = _encodings(planner, params, observation)
  for name in ('tokens', 'mask', 'cls', 'route_feature'):
    got, want = getattr(grouped, name), getattr(whole, name)
    assert got.shape == want.shape, name
    np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5, err_msg=name)
  assert np.array_equal(grouped.mask, whole.mask)


@pytest.mark.slow  # compiles the demo policy twice at batch 59
def test_the_demo_planner_acts_as_without_groups(monkeypatch):
  planner, params, config = checkpoint.load_planner(ROOT / 'checkpoints' /
                                                    'demo')
  policy = jax.jit(make_policy(planner, checkpoint.generative_config(config),
                               PolicyConfig(steps=1)))
  batch = 2 * planner_lib.encode_group_size(planner.encoder, 188) + 3
  observation = models_helpers.random_observation(5, (batch,))
  rng = jax.random.key(0)
  grouped = policy(params, observation, rng).data
  monkeypatch.setattr(planner_lib, 'ENCODE_GROUP_BYTES', 2 ** 40)
  whole = jax.jit(make_policy(planner, checkpoint.generative_config(config),
                              PolicyConfig(steps=1)))(
                                  params, observation, rng).data
  assert grouped.shape == (batch, 3)
  np.testing.assert_allclose(grouped, whole, rtol=1e-5, atol=1e-5)
