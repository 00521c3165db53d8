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


def _assert_round_trips(space, rtol, atol):
  """encode(decode(x)) == x for any encoded x, to float32 rounding (within
  `rtol`, `atol`), and decode(encode(raw)) == raw over the ranges; returns
  the encoded draws."""
  encoded = RNG.normal(0, 3, (1000, 3)).astype(np.float32)
  back = actions.normalize(actions.denormalize(encoded, space, clip=False),
                           space)
  np.testing.assert_allclose(back, encoded, rtol=rtol, atol=atol)
  low, high = np.array(RANGES.low), np.array(RANGES.high)
  raw = RNG.uniform(low, high, (1000, 3)).astype(np.float32)
  np.testing.assert_allclose(
      actions.denormalize(actions.normalize(raw, space), space), raw,
      atol=2e-6)
  return encoded


def test_round_trips():
  encoded = _assert_round_trips(SPACE, rtol=1e-5, atol=2e-6)
  standardised = actions.standardize(actions.unstandardize(encoded, SPACE),
                                     SPACE)
  np.testing.assert_allclose(standardised, encoded, rtol=1e-6, atol=1e-6)
  low, high = np.array(RANGES.low), np.array(RANGES.high)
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


# -- companding (`ActionSpace.compand`) ------------------------------------

COMPANDED = actions.ActionSpace(mean=MEAN, std=STD, compand=('dy',))


def test_compand_keeps_logged_steps_and_compresses_corrections():
  plain = np.asarray(actions.normalize(_raw(STEPS), SPACE))
  companded = np.asarray(actions.normalize(_raw(STEPS), COMPANDED))
  # dx and dyaw are untouched, bit for bit.
  np.testing.assert_array_equal(companded[:, [0, 2]], plain[:, [0, 2]])
  # dy = 0.5 asinh(s / 0.5) of the standardised s: close to s on the log.
  np.testing.assert_allclose(
      companded[:, 1], actions.SIGMA_DATA * np.arcsinh(
          plain[:, 1] / actions.SIGMA_DATA), rtol=1e-5, atol=1e-6)
  # The logged dy keeps most of its spread (Gaussian at std 0.5: 0.80 of
  # it; asinh bends from about one sigma_data on).
  assert 0.75 < companded[:, 1].std() / plain[:, 1].std() < 0.85
  # A correction of 0.1 m a step (1 m over 10 steps) is ~13 standardised
  # units of the logged dy's spread; companded it is ~2.
  step = np.array([[1.0, 0.1, 0.0]], np.float32)
  assert 9 < float(actions.normalize(step, SPACE)[0, 1]) < 15
  assert 1.5 < float(actions.normalize(step, COMPANDED)[0, 1]) < 2.5


def test_compand_round_trips():
  _assert_round_trips(COMPANDED, rtol=1e-4, atol=1e-5)
  high = np.array(RANGES.high)
  # Far beyond the ranges sinh overflows to inf, which decoding clips.
  out = np.asarray(actions.denormalize(np.full((1, 3), 60.0, np.float32),
                                       COMPANDED))
  assert np.all(np.isfinite(out)) and out[0, 1] == np.float32(high[1])


def test_compand_without_statistics_and_off_by_default():
  ranges_only = actions.ActionSpace(compand=('dy', 'dyaw'))
  x = RNG.normal(0, 0.3, (100, 3)).astype(np.float32)
  out = np.asarray(actions.standardize(x, ranges_only))
  np.testing.assert_array_equal(out[:, 0], x[:, 0])
  np.testing.assert_allclose(out[:, 1:], actions.SIGMA_DATA * np.arcsinh(
      x[:, 1:] / actions.SIGMA_DATA), rtol=1e-5, atol=1e-7)
  assert actions.ActionSpace().compand == ()
  np.testing.assert_array_equal(actions.standardize(x, actions.ActionSpace()),
                                x)


def test_compand_config_round_trip_and_absent_field():
  block = planner_config.action_config(COMPANDED)
  assert actions.ActionSpace.from_config(block) == COMPANDED
  assert planner_config.get_config().action.compand == ()
  # A config.json written before the field (or with a JSON list).
  legacy = dict(block.to_dict())
  legacy.pop('compand')
  assert actions.ActionSpace.from_config(legacy).compand == ()
  listed = dict(block.to_dict(), compand=['dy'])
  assert actions.ActionSpace.from_config(listed) == COMPANDED


@pytest.mark.parametrize('compand', [('dz',), ('dy', 'dy')])
def test_compand_refuses_unknown_or_repeated_names(compand):
  with pytest.raises(ValueError, match='action.compand'):
    actions.ActionSpace(compand=compand)


def test_a_distilled_student_takes_its_teachers_compand():
  # Imported here: the trainer module pulls in the whole training stack.
  from cplanner_jax.train import trainer
  student = ml_collections.ConfigDict({'planner': {
      'action': planner_config.action_config(actions.ActionSpace())}})
  teacher = ml_collections.ConfigDict({'planner': {
      'action': planner_config.action_config(COMPANDED)}})
  taken = trainer.with_teacher_actions(student, teacher)
  assert actions.ActionSpace.from_config(taken.planner.action) == COMPANDED
  # A teacher's config.json from before the field: none.
  legacy = teacher.to_dict()
  del legacy['planner']['action']['compand']
  taken = trainer.with_teacher_actions(
      ml_collections.ConfigDict({'planner': {'action': dict(
          planner_config.action_config(COMPANDED).to_dict())}}),
      ml_collections.ConfigDict(legacy))
  assert taken.planner.action.compand == ()


def test_residual_config_round_trip_and_absent_field():
  residual = actions.ActionSpace(residual=True, residual_range=(-0.5, 0.7))
  block = planner_config.action_config(residual)
  assert actions.ActionSpace.from_config(block) == residual
  assert not planner_config.get_config().action.residual
  # A config.json written before the option: absolute dx.
  legacy = dict(block.to_dict())
  for field in ('residual', 'residual_range'):
    legacy.pop(field)
  assert actions.ActionSpace.from_config(legacy) == RANGES


def test_residual_statistics_are_those_of_the_logged_change_of_speed():
  """A log at 5 m/s that brakes at 2 m/s^2 from t = 3 s to rest, whose
  speed at each frame is that of the step into it (as the simulator's
  DeltaLocal leaves it): the residual dx is the change of the step, -0.02
  m while braking, 0 elsewhere, and decodes back to the logged step."""
  from cplanner_jax.data import datatypes  # pylint: disable=g-import-not-at-top
  n = datatypes.NUM_FRAMES
  t = np.arange(n, dtype=np.float32) * 0.1
  step_speed = np.maximum(5.0 - 2.0 * np.maximum(t - 3.0, 0.0), 0.0)
  x = np.concatenate([[0.0], np.cumsum(step_speed[:-1] * 0.1)])
  speed = np.concatenate([[5.0], step_speed[:-1]])  # of the step into t
  field = lambda a: np.asarray(a, np.float32)[None, None]
  log = datatypes.Trajectory(
      x=field(x), y=field(np.zeros(n)), z=field(np.zeros(n)),
      yaw=field(np.zeros(n)), vel_x=field(speed), vel_y=field(np.zeros(n)),
      valid=np.ones((1, 1, n), bool),
      timestamp_micros=np.zeros((1, 1, n), np.int32),
      length=field(np.full(n, 4.5)), width=field(np.full(n, 2.0)),
      height=field(np.full(n, 1.5)))
  is_sdc = np.ones((1, 1), bool)
  residual = actions.ActionSpace(residual=True)
  targets, mask = action_statistics.step_targets(log, is_sdc, (10, 80),
                                                 residual)
  absolute, _ = action_statistics.step_targets(log, is_sdc, (10, 80),
                                               RANGES)
  assert np.all(mask)
  frames = slice(10, 81)
  raw = actions.denormalize(targets, residual,
                            ego_speed=speed[None, frames])
  np.testing.assert_allclose(raw, actions.denormalize(absolute, RANGES),
                             atol=1e-5)
  half = (residual.residual_range[1] - residual.residual_range[0]) / 2
  residual_dx = np.asarray(targets)[0, :, 0] * half
  expected = (step_speed[frames] - speed[frames]) * 0.1
  np.testing.assert_allclose(residual_dx, expected, atol=1e-5)
  assert expected.min() == pytest.approx(-0.02, abs=1e-5)
  assert np.sum(expected != 0) > 10
