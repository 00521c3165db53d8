"""The recovery diagnostic's statistics and its offset log states.

`benchmarks/recovery_diagnostic.py` is loaded from its path (benchmarks/
is not a package). No trained checkpoint: synthetic policies whose answers
are known, and the sample builder's offset on a random scenario.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cplanner_jax import tokenize
from cplanner_jax.data import testing
from cplanner_jax.models import actions as actions_lib
from cplanner_jax.sim.dynamics import base as dynamics_base
from cplanner_jax.train import dataset as dataset_lib
from cplanner_jax.train import samples as samples_lib
from tests.benchmark_helpers import load_benchmark


@pytest.fixture(scope='module')
def diagnostic():
  return load_benchmark('recovery_diagnostic')


def test_slope_of_a_policy_that_steers_back_half_the_offset(diagnostic):
  offsets = np.asarray(diagnostic.LATERAL_OFFSETS)
  rng = np.random.default_rng(0)
  bias = rng.normal(0.0, 0.1, (50, 1))  # per observation, not per offset
  fit = diagnostic.fit_slopes(offsets, bias - 0.5 * offsets[None, :])
  assert fit['slope'] == pytest.approx(-0.5, abs=1e-12)
  assert fit['stderr'] == pytest.approx(0.0, abs=1e-12)
  assert fit['negative_share'] == 1.0
  assert fit['num'] == 50


def test_slope_of_a_drifting_policy_is_positive_with_its_stderr(diagnostic):
  offsets = np.asarray(diagnostic.YAW_OFFSETS)
  rng = np.random.default_rng(1)
  slopes = rng.normal(0.3, 0.2, 400)
  values = slopes[:, None] * offsets[None, :] + rng.normal(0, 1, (400, 1))
  fit = diagnostic.fit_slopes(offsets, values)
  assert fit['slope'] == pytest.approx(slopes.mean(), abs=1e-9)
  assert fit['stderr'] == pytest.approx(slopes.std(ddof=1) / 20, rel=1e-6)
  assert 0.0 < fit['negative_share'] < 0.2
  with pytest.raises(ValueError, match='offsets'):
    diagnostic.fit_slopes(offsets, values[:, :2])


def _policy(noise: float):
  """A policy on `[1, 3]` 'observations': the observation as the step, plus
  `noise` times a normal draw of its key."""

  def policy(params, observation, rng):
    del params
    data = observation + noise * jax.random.normal(rng, observation.shape)
    return dynamics_base.Action(data=data, valid=jnp.ones((1, 1), bool))

  return policy


def test_spread_of_a_deterministic_policy_is_zero(diagnostic):
  observations = jnp.asarray([[2.0, 0.1, 0.01], [0.5, -0.2, 0.0],
                              [1.0, 0.0, 0.1]])
  keys = jax.random.split(jax.random.key(0), 3)
  steps = diagnostic.spread_steps(_policy(0.0), None, observations, keys,
                                  draws=64, chunk=2)
  assert steps.shape == (3, 64, 3)
  np.testing.assert_array_equal(steps, np.broadcast_to(
      np.asarray(observations)[:, None], steps.shape))
  spread = diagnostic.step_spread(steps)
  assert spread['position_m'] == pytest.approx(0.0, abs=1e-12)
  assert spread['dyaw_rad'] == pytest.approx(0.0, abs=1e-12)


def test_spread_of_a_noisy_policy_is_its_noise(diagnostic):
  observations = jnp.zeros((40, 3))
  keys = jax.random.split(jax.random.key(1), 40)
  steps = diagnostic.spread_steps(_policy(0.2), None, observations, keys,
                                  draws=256, chunk=16)
  spread = diagnostic.step_spread(steps)
  # sqrt(0.2^2 + 0.2^2); the draws of different observations differ.
  assert spread['position_m'] == pytest.approx(0.2 * np.sqrt(2), rel=0.05)
  assert not np.allclose(steps[0], steps[1])


def test_spread_of_gaussian_steps_is_their_position_std(diagnostic):
  rng = np.random.default_rng(2)
  steps = rng.normal(0.0, 1.0, (200, 4096, 3)) * np.asarray([0.3, 0.4, 0.01])
  spread = diagnostic.step_spread(steps)
  assert spread['position_m'] == pytest.approx(0.5, rel=0.02)
  assert spread['dx_m'] == pytest.approx(0.3, rel=0.02)
  assert spread['dyaw_rad'] == pytest.approx(0.01, rel=0.02)


def test_recovery_summary_reads_each_kind_against_its_own_offsets(
    diagnostic):
  # A policy correcting lateral drift by -0.5 per metre and heading drift
  # by -1 per radian, on both kinds of offset.
  steps, expert = {}, {}
  for name, lateral, yaw in diagnostic.OFFSET_KINDS:
    lat, dyaw = np.asarray(lateral), np.asarray(yaw)
    step = np.stack([np.full_like(lat, 1.0), -0.5 * lat, -dyaw], -1)
    steps[name] = np.broadcast_to(step, (3,) + step.shape)
    expert[name] = np.zeros_like(steps[name])
  summary = diagnostic.recovery_summary(steps, expert)
  assert summary['lateral']['dy_slope']['slope'] == pytest.approx(-0.5)
  assert summary['yaw']['dyaw_slope']['slope'] == pytest.approx(-1.0)
  assert summary['yaw']['dy_slope']['slope'] == pytest.approx(0.0)
  assert summary['lateral']['expert_dy_slope']['slope'] == 0.0


@pytest.fixture(scope='module')
def scenario():
  config = tokenize.TokenizerConfig()
  example = dataset_lib.training_scenario(testing.random_scenario(3), config)
  return jax.tree.map(jnp.asarray, example)


def test_zero_offset_is_the_log_state_and_its_expert_step(scenario):
  config = samples_lib.SampleConfig()
  t = 30
  state, expert = samples_lib.offset_log_state(scenario, t, 0.0, 0.0, 0.0,
                                               config)
  log_state = samples_lib.log_replay_state(scenario, t)
  jax.tree.map(np.testing.assert_array_equal, state.sim_trajectory,
               log_state.sim_trajectory)
  sdc = int(np.argmax(scenario.object_metadata.is_sdc))
  targets, _ = actions_lib.expert_action_targets(
      scenario.log_trajectory, sdc, t, 1)
  space = config.action_space
  np.testing.assert_allclose(
      expert, np.clip(targets[0], space.low, space.high), atol=1e-5)


def test_an_offset_moves_the_ego_in_its_own_frame_and_the_expert_back(
    scenario):
  config = samples_lib.SampleConfig()
  t, lateral, yaw = 30, 0.1, 0.02
  sdc = int(np.argmax(scenario.object_metadata.is_sdc))
  base, base_step = samples_lib.offset_log_state(scenario, t, 0.0, 0.0, 0.0,
                                                 config)
  moved, step = samples_lib.offset_log_state(scenario, t, 0.0, lateral, yaw,
                                             config)
  heading = float(base.sim_trajectory.yaw[sdc, t])
  shift = np.asarray([moved.sim_trajectory.x[sdc, t] -
                      base.sim_trajectory.x[sdc, t],
                      moved.sim_trajectory.y[sdc, t] -
                      base.sim_trajectory.y[sdc, t]])
  np.testing.assert_allclose(
      shift, lateral * np.asarray([-np.sin(heading), np.cos(heading)]),
      atol=1e-5)
  assert float(moved.sim_trajectory.yaw[sdc, t]) == pytest.approx(
      heading + yaw, abs=1e-6)
  # Every other object and frame is the log's.
  others = np.arange(scenario.object_metadata.is_sdc.shape[0]) != sdc
  np.testing.assert_array_equal(moved.sim_trajectory.x[others],
                                base.sim_trajectory.x[others])
  # The way back turns against the yaw offset, exactly, when unclipped.
  assert abs(float(base_step[2])) + yaw < config.action_space.high[2]
  assert float(step[2]) == pytest.approx(float(base_step[2]) - yaw, abs=1e-5)


def test_reaction_needs_two_standard_errors(diagnostic):
  fit = lambda slope, stderr: {'slope': slope, 'stderr': stderr}
  expert = fit(-1.0, 0.0)
  assert diagnostic.reaction(fit(-0.3, 0.1), expert) == 'steers back'
  assert diagnostic.reaction(fit(-0.1, 0.1), expert) == 'none'
  assert diagnostic.reaction(fit(0.25, 0.1), expert) == 'drifts on'
  # Significant but below MIN_REACTION of the expert's slope: no reaction.
  assert diagnostic.reaction(fit(0.001, 0.0001), expert) == 'none'


def test_held_out_states_are_on_the_log_for_a_trained_recipe(diagnostic):
  # A workdir of the default recipe (perturbed starts and aggregation on):
  # the diagnostic's samples are still the log's own states.
  import types  # pylint: disable=g-import-not-at-top
  from cplanner_jax.configs import demo  # pylint: disable=g-import-not-at-top
  config = demo.get_config()
  planner = types.SimpleNamespace(tokenizer=tokenize.TokenizerConfig(),
                                  action_space=actions_lib.ActionSpace())
  samples = diagnostic.held_out_config(config, planner, frames=3)
  assert samples.frames_per_scenario == 3
  assert samples.perturbation == samples_lib.PerturbationConfig()
  assert samples.aggregation.frames == 0
