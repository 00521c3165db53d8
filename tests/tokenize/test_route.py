"""S_route: arc-length resampling ahead of the ego, masking past the log."""

import jax
import jax.numpy as jnp
import numpy as np

from tokenize_helpers import make_scenario
from tokenize_helpers import observe

T = np.arange(91)


def _assert_masked_zero(obs):
  assert np.all(obs.route[~obs.route_mask] == 0)


def test_route_past_the_end_of_the_log():
  # The log runs 0.5 m/frame along +x for frames 0..30 (15 m), then ends.
  # At frame 10 the ego is at x = 5: points at 5, 7, ..., 15 (k = 0..5) are
  # on the log, k >= 6 lies past its end.
  sdc = dict(x=T * 0.5, y=0.0, yaw=0.0, is_sdc=True, valid=T <= 30)
  obs, _, _ = observe(make_scenario([sdc]))
  _assert_masked_zero(obs)
  np.testing.assert_array_equal(obs.route_mask, np.arange(20) <= 5)
  np.testing.assert_allclose(obs.route[:6],
                             [[2.0 * k, 0, 0] for k in range(6)], atol=1e-5)


def test_rotated_and_offset_ego():
  # The log heads along +y from (3, -10); the simulated ego stands 1 m to
  # the log's right (x = 4) at y = 0, turned 0.2 rad left of the log.
  sdc = dict(x=3.0, y=-10 + T * 1.0, yaw=np.pi / 2, is_sdc=True)
  scenario = make_scenario([sdc])
  _, _, state = observe(scenario)
  sim = state.sim_trajectory
  at_now = lambda a, v: a.at[0, 10].set(v)
  state = state.replace(sim_trajectory=sim.replace(
      x=at_now(sim.x, 4.0), y=at_now(sim.y, 0.0),
      yaw=at_now(sim.yaw, np.pi / 2 + 0.2)))
  obs, _, _ = observe(scenario, state=state)
  assert obs.route_mask.all()
  # Log point at arc s0 + 2k is global (3, 2k); in the ego frame at (4, 0)
  # with yaw pi/2 + 0.2: rotate (-1, 2k) by -(pi/2 + 0.2).
  yaw = np.pi / 2 + 0.2
  offsets = np.stack([np.full(20, -1.0), 2.0 * np.arange(20)], -1)
  c, s = np.cos(-yaw), np.sin(-yaw)
  expected_xy = offsets @ np.array([[c, s], [-s, c]])
  np.testing.assert_allclose(obs.route[:, :2], expected_xy, atol=1e-4)
  np.testing.assert_allclose(obs.route[:, 2], -0.2, atol=1e-5)


def test_turn_interpolates_position_and_logged_yaw():
  # 10 m east, then north, with the logged yaw turning 0 -> pi/2 at the
  # corner frame. Ego at frame 10 = the start of the log here (x = 0).
  x = np.where(T <= 10 + 10, np.clip(T - 10, 0, None) * 1.0, 10.0)
  y = np.where(T <= 20, 0.0, (T - 20) * 1.0)
  yaw = np.where(T < 20, 0.0, np.pi / 2)
  x[:10] = 0.0
  sdc = dict(x=x, y=y, yaw=yaw, is_sdc=True)
  obs, _, _ = observe(make_scenario([sdc]))
  # Points 2k m along: k <= 5 on the east leg, then (10, 2k - 10) north.
  np.testing.assert_allclose(obs.route[5], [10, 0, np.pi / 2], atol=1e-5)
  np.testing.assert_allclose(obs.route[8, :2], [10, 6], atol=1e-5)
  np.testing.assert_allclose(obs.route[8, 2], np.pi / 2, atol=1e-5)
  np.testing.assert_allclose(obs.route[3, :2], [6, 0], atol=1e-5)
  assert obs.route_mask.all()


def test_yaw_interpolation_takes_the_short_way():
  from cplanner_jax.tokenize.static import LogPath
  from cplanner_jax.tokenize import route_features
  path = LogPath(
      xy=jnp.array([[0., 0.], [2., 0.]]), yaw=jnp.array([3.0, -3.0]),
      arc_length=jnp.array([0., 2.]), valid=jnp.array([True, True]))
  features = jax.jit(lambda p, xy, yaw: route_features(
      p, xy, yaw, num_points=3, spacing=1.0))
  route, mask = features(path, jnp.zeros(2), jnp.zeros(()))
  np.testing.assert_array_equal(mask, [True, True, True])
  # Halfway between 3.0 and -3.0 across +-pi, not 0.
  assert abs(abs(float(route[1, 2])) - np.pi) < 1e-3


def test_single_valid_frame_log():
  sdc = dict(x=4.0, y=1.0, yaw=0.0, is_sdc=True, valid=T == 10)
  obs, _, _ = observe(make_scenario([sdc]))
  np.testing.assert_array_equal(obs.route_mask, np.arange(20) == 0)
  np.testing.assert_allclose(obs.route[0], 0, atol=1e-6)
  _assert_masked_zero(obs)
