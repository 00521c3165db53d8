"""The action standardisation: mean 0 and std SIGMA_DATA per dimension on
the statistics it was given, its round trips, and the legacy encoding of
spaces (and configs) without statistics."""

import jax.numpy as jnp
import ml_collections
import numpy as np
import pytest

from cplanner_jax.configs import planner as planner_config
from cplanner_jax.models import actions
from cplanner_jax.train import action_statistics

# Range-normalised steps with the generated suite's spread: dx around
# -0.76 (~3.6 m/s), dy and dyaw small.
RNG = np.random.default_rng(0)
STEPS = np.stack([RNG.normal(-0.76, 0.19, 50_000),
                  RNG.normal(0.0, 0.0104, 50_000),
                  RNG.normal(0.007, 0.088, 50_000)], -1).astype(np.float32)
MEAN, STD, _ = action_statistics.moments(STEPS)
SPACE = actions.ActionSpace(mean=MEAN, std=STD)
RANGES = actions.ActionSpace()


def _raw(normalized):
  centre = (np.array(RANGES.high) + np.array(RANGES.low)) / 2
  half = (np.array(RANGES.high) - np.array(RANGES.low)) / 2
  return (normalized * half + centre).astype(np.float32)


def test_standardised_steps_have_mean_zero_and_std_sigma_data():
  encoded = np.asarray(actions.normalize(_raw(STEPS), SPACE), np.float64)
  np.testing.assert_allclose(encoded.mean(0), 0.0, atol=1e-4)
  np.testing.assert_allclose(encoded.std(0), actions.SIGMA_DATA, rtol=1e-4)
  # On the ranges alone, dy and dyaw decisions are ~0.01 and ~0.09 wide.
  plain = np.asarray(actions.normalize(_raw(STEPS), RANGES))
  assert plain[:, 1].std() < 0.02 and plain[:, 2].std() < 0.1


def test_round_trips():
  # encode(decode(x)) == x, to float32 rounding, for any encoded x.
  encoded = RNG.normal(0, 3, (1000, 3)).astype(np.float32)
  back = actions.normalize(actions.denormalize(encoded, SPACE, clip=False),
                           SPACE)
  np.testing.assert_allclose(back, encoded, rtol=1e-5, atol=2e-6)
  standardised = actions.standardize(actions.unstandardize(encoded, SPACE),
                                     SPACE)
  np.testing.assert_allclose(standardised, encoded, rtol=1e-6, atol=1e-6)
  # decode(encode(raw)) == raw over the ranges.
  low, high = np.array(RANGES.low), np.array(RANGES.high)
  raw = RNG.uniform(low, high, (1000, 3)).astype(np.float32)
  np.testing.assert_allclose(
      actions.denormalize(actions.normalize(raw, SPACE), SPACE), raw,
      atol=2e-6)
  # Decoding clips on the ranges, after undoing the standardisation.
  out = np.asarray(actions.denormalize(encoded * 100, SPACE))
  assert np.all(out >= low - 1e-6) and np.all(out <= high + 1e-6)
  assert np.any(out == np.float32(high)) and np.any(out == np.float32(low))


def test_a_space_without_statistics_is_the_range_map_bit_for_bit():
  # The expressions of the encoding before standardisation, in jnp (XLA's
  # float32 division may round otherwise than NumPy's).
  x = jnp.asarray(RNG.normal(0, 1, (1000, 3)).astype(np.float32))
  centre = (np.array(RANGES.high, np.float32) +
            np.array(RANGES.low, np.float32)) / 2
  half = (np.array(RANGES.high, np.float32) -
          np.array(RANGES.low, np.float32)) / 2
  np.testing.assert_array_equal(actions.denormalize(x, RANGES, clip=False),
                                x * half + centre)
  np.testing.assert_array_equal(actions.normalize(x, RANGES),
                                (x - centre) / half)
  np.testing.assert_array_equal(actions.standardize(x, RANGES), x)


def test_configs_choose_the_encoding():
  config = planner_config.get_config('tiny').action
  assert config.standardize and config.mean is None
  # Not fitted yet: the ranges.
  assert actions.ActionSpace.from_config(config) == RANGES
  config.mean, config.std = MEAN, STD
  assert actions.ActionSpace.from_config(config) == SPACE
  # A config.json from before standardisation (no such fields), or
  # standardize off: the ranges, whatever statistics are there.
  legacy = {'horizon': 1, 'ranges': config.ranges.to_dict()}
  assert actions.ActionSpace.from_config(legacy) == RANGES
  config.standardize = False
  assert actions.ActionSpace.from_config(config) == RANGES
  # JSON lists come back as the same (hashable) space.
  as_json = ml_collections.ConfigDict(
      {'horizon': 1, 'ranges': config.ranges.to_dict(), 'standardize': True,
       'mean': list(MEAN), 'std': list(STD)})
  assert actions.ActionSpace.from_config(as_json) == SPACE
  with pytest.raises(ValueError, match='both or neither'):
    actions.ActionSpace(mean=MEAN)
  with pytest.raises(ValueError, match='action.std'):
    actions.ActionSpace(mean=MEAN, std=(0.1, 0.0, 0.1))


def test_moments_floor_a_constant_dimension_and_refuse_no_data():
  steps = STEPS.copy()
  steps[:, 1] = 0.25
  mean, std, count = action_statistics.moments(steps)
  assert count == len(steps) and mean[1] == 0.25
  assert std[1] == actions.MIN_STD
  with pytest.raises(ValueError, match='frame_range'):
    action_statistics.moments(np.zeros((0, 3)))


def test_a_config_from_before_standardisation_keeps_the_range_encoding():
  # A config.json written before standardisation has no such fields: it
  # reads back as the range encoding it was trained with.
  from cplanner_jax.configs import planner as planner_config  # pylint: disable=g-import-not-at-top
  action = planner_config.get_config('small').action.to_dict()
  for field in ('standardize', 'mean', 'std'):
    action.pop(field, None)
  assert actions.ActionSpace.from_config(action) == RANGES


def test_the_committed_checkpoints_carry_their_fitted_statistics():
  import json  # pylint: disable=g-import-not-at-top
  import pathlib  # pylint: disable=g-import-not-at-top
  root = pathlib.Path(__file__).resolve().parents[2] / 'checkpoints'
  for name in ('demo', 'demo_mlp'):
    config = json.loads((root / name / 'config.json').read_text())
    action = config['planner']['action']
    assert action['standardize'], name
    space = actions.ActionSpace.from_config(action)
    assert space != RANGES, name
    assert len(action['mean']) == 3 and len(action['std']) == 3, name
    assert all(s > 0 for s in action['std']), name
