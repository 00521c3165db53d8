"""IDM route following at every branch of `docs/WAYMAX.md` ("Route following"),
from hand-computed cases: the end test on the advanced point, the velocity
along the yaw before the projection, the slowest lead at the first colliding
copy, removal only above 1 m/s with `invalidate_on_end`, and the 0.01 m
creep of parked agents without it."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cplanner_jax.data import datatypes
from cplanner_jax.sim.agents import idm
from cplanner_jax.sim.config import IDMConfig

_route_update = jax.jit(idm.idm_route_update, static_argnums=(2, 3))
_find_lead = jax.jit(idm.find_lead, static_argnums=1)
DT = 0.1
A = 2.0  # IDM max acceleration
V0 = 30.0  # IDM desired speed


def _free_speed(v):
  """v' of an agent without a lead: v + dt a (1 - (v / v0)^4)."""
  return v + DT * A * (1 - (v / V0)**4)


def _frame(x, y, yaw, speed, length=4.0, width=2.0, valid=True):
  n = np.shape(x)
  f32 = lambda v: jnp.asarray(np.broadcast_to(np.asarray(v, np.float32), n))
  yaw, speed = np.asarray(yaw, np.float32), np.asarray(speed, np.float32)
  return datatypes.Trajectory(
      x=f32(x), y=f32(y), z=f32(0.0), vel_x=f32(speed * np.cos(yaw)),
      vel_y=f32(speed * np.sin(yaw)), yaw=f32(yaw),
      valid=jnp.asarray(np.broadcast_to(valid, n)),
      timestamp_micros=jnp.zeros(n, jnp.int32), length=f32(length),
      width=f32(width), height=f32(1.5))


def _routes(num_objects, last_x=30, lanes=None):
  """Logs along the x axis, a waypoint every metre from x = 0 to `last_x`
  (the last valid one), heading 0; object i's on the line y = lanes[i]
  (default 0 for all)."""
  num_frames = datatypes.NUM_FRAMES
  lanes = np.zeros(num_objects) if lanes is None else np.asarray(lanes)
  valid = np.arange(num_frames) <= last_x
  x = np.broadcast_to(np.arange(num_frames), (num_objects, num_frames))
  y = np.broadcast_to(lanes[:, None], (num_objects, num_frames))
  return _frame(x, y, 0.0, 10.0, valid=valid)


@pytest.mark.parametrize('invalidate_on_end', [False, True])
def test_end_test_is_made_on_the_advanced_point(invalidate_on_end):
  # 0.6 m before the last waypoint at 10 m/s: the current position is not
  # within 0.05 m of the end, but the advanced point p (x = 30.41) has the
  # last waypoint as its nearest: the agent has reached the end.
  current = _frame([29.4], [0.0], [0.0], [10.0])
  out = _route_update(current, _routes(1), IDMConfig(), invalidate_on_end)
  v1 = _free_speed(10.0)
  p_x = 29.4 + (10.0 + v1) / 2 * DT
  if invalidate_on_end:
    # v' = 10.2 > 1 m/s: removed.
    assert not bool(out.valid[0])
  else:
    # Projected past the end (extrapolated), previous velocity kept.
    assert bool(out.valid[0])
    np.testing.assert_allclose(out.x, [p_x], rtol=1e-6)
    np.testing.assert_allclose(out.y, [0.0], atol=1e-6)
    np.testing.assert_allclose(out.vel_x, [10.0], rtol=1e-6)
    np.testing.assert_allclose(out.vel_y, [0.0], atol=1e-6)


def test_not_at_the_end_one_waypoint_earlier():
  # 1.6 m before the end: p = 29.41, nearest waypoint 29, 1 m from the last.
  current = _frame([28.4], [0.0], [0.0], [10.0])
  for invalidate_on_end in (False, True):
    out = _route_update(current, _routes(1), IDMConfig(), invalidate_on_end)
    assert bool(out.valid[0])
    np.testing.assert_allclose(out.vel_x, [_free_speed(10.0)], rtol=1e-6)


@pytest.mark.parametrize('invalidate_on_end', [False, True])
def test_off_route_by_more_than_5m_has_reached_the_end(invalidate_on_end):
  # 6 m beside the route, heading 0.3 rad, 3 m/s: p lies 6.09 m from its
  # nearest waypoint (x = 10). A second, slow agent (0.5 m/s) likewise.
  current = _frame([10.0, 50.0], [6.0, 106.0], [0.3, 0.3], [3.0, 0.5])
  out = _route_update(current, _routes(2, last_x=80, lanes=[0.0, 100.0]),
                      IDMConfig(), invalidate_on_end)
  v1 = _free_speed(np.array([3.0, 0.5]))
  advance = (np.array([3.0, 0.5]) + v1) / 2 * DT
  p_x = np.array([10.0, 50.0]) + advance * np.cos(0.3)
  if invalidate_on_end:
    # The fast one is removed; the slow one (v' = 0.7) snaps to w, stopped.
    np.testing.assert_array_equal(out.valid, [False, True])
    np.testing.assert_allclose(out.x[1], 50.0, atol=1e-6)
    np.testing.assert_allclose(out.y[1], 100.0, atol=1e-6)
    np.testing.assert_allclose([out.vel_x[1], out.vel_y[1]], [0.0, 0.0])
  else:
    # Projected onto w's line, the previous velocity unchanged.
    np.testing.assert_array_equal(out.valid, [True, True])
    np.testing.assert_allclose(out.x, p_x, rtol=1e-6)
    np.testing.assert_allclose(out.y, [0.0, 100.0], atol=1e-6)
    np.testing.assert_allclose(out.vel_x, current.vel_x, rtol=1e-6)
    np.testing.assert_allclose(out.vel_y, current.vel_y, rtol=1e-6)
  np.testing.assert_allclose(out.yaw, [0.0, 0.0], atol=1e-6)


def test_velocity_is_along_the_yaw_before_the_projection():
  current = _frame([20.3], [1.0], [0.2], [10.0])
  out = _route_update(current, _routes(1, last_x=90), IDMConfig(), False)
  v1 = _free_speed(10.0)
  advance = (10.0 + v1) / 2 * DT
  np.testing.assert_allclose(out.x, [20.3 + advance * np.cos(0.2)],
                             rtol=1e-6)
  np.testing.assert_allclose(out.y, [0.0], atol=1e-6)
  np.testing.assert_allclose(out.yaw, [0.0], atol=1e-6)  # w's yaw
  np.testing.assert_allclose(out.vel_x, [v1 * np.cos(0.2)], rtol=1e-6)
  np.testing.assert_allclose(out.vel_y, [v1 * np.sin(0.2)], rtol=1e-6)


def test_lead_speed_is_the_slowest_object_at_the_first_colliding_copy():
  # Agent 0 (4 x 2 m) at the origin. Objects 1 (8 m/s) and 2 (3 m/s) both
  # overlap copy 4 (front at 6 m > their rear at 5.75 m); object 3 (stopped)
  # only overlaps copy 6. The lead: distance 4, speed 3 (not object 1's,
  # the lowest index, nor object 3's, the slowest overall).
  frame = _frame([0.0, 7.75, 7.75, 9.75], [0.0, 0.6, -0.6, 0.0], 0.0,
                 [10.0, 8.0, 3.0, 0.0])
  has_lead, distance, speed = _find_lead(frame, IDMConfig())
  assert bool(has_lead[0])
  np.testing.assert_allclose(distance[0], 4.0)
  np.testing.assert_allclose(speed[0], 3.0)


def test_invalidate_on_end_removes_only_above_1_mps_and_freezes_the_rest():
  # Three agents at the ends of their own routes, 100 m apart (no leads):
  # 0 parked exactly at its last waypoint, 1 a little off it and turned,
  # crawling (v' = 0.7), 2 at 0.9 m/s (v' = 1.1 > 1).
  lanes = [0.0, 100.0, 200.0]
  current = _frame([30.0, 30.02, 29.98], [0.0, 100.03, 200.0],
                   [0.0, 0.1, 0.0], [0.0, 0.5, 0.9])
  out = _route_update(current, _routes(3, lanes=lanes), IDMConfig(), True)
  np.testing.assert_array_equal(out.valid, [True, True, False])
  # The stopped ones snap to the waypoint itself, with its yaw and zero
  # velocity.
  np.testing.assert_allclose(out.x[:2], [30.0, 30.0], atol=1e-6)
  np.testing.assert_allclose(out.y[:2], [0.0, 100.0], atol=1e-6)
  np.testing.assert_allclose(out.yaw[:2], [0.0, 0.0], atol=1e-6)
  np.testing.assert_array_equal(out.vel_x[:2], [0.0, 0.0])
  np.testing.assert_array_equal(out.vel_y[:2], [0.0, 0.0])


def test_removal_speed_threshold_is_on_the_idm_speed():
  # Alone (no leads): v = 0.75 gives v' = 0.95 (kept), v = 0.85 gives
  # v' = 1.05 (removed).
  for v, kept in ((0.75, True), (0.85, False)):
    assert (_free_speed(v) > 1.0) != kept
    out = _route_update(_frame([30.0], [0.0], [0.0], [v]), _routes(1),
                        IDMConfig(), True)
    assert bool(out.valid[0]) == kept


def test_parked_agent_creeps_1cm_a_step_without_invalidate_on_end():
  # v = 0: v' = 0.2, p = x + (0 + 0.2) / 2 * 0.1 = x + 0.01; the projection
  # past the end keeps it, and the reported velocity stays (0, 0).
  state = _frame([30.0], [0.0], [0.0], [0.0])
  for step in range(1, 4):
    state = _route_update(state, _routes(1), IDMConfig(), False)
    np.testing.assert_allclose(state.x, [30.0 + 0.01 * step], rtol=1e-6)
    np.testing.assert_array_equal(state.vel_x, [0.0])
    np.testing.assert_array_equal(state.vel_y, [0.0])
    assert bool(state.valid[0])
  # With invalidate_on_end the same agent is frozen in place.
  state = _frame([30.0], [0.0], [0.0], [0.0])
  for _ in range(3):
    state = _route_update(state, _routes(1), IDMConfig(), True)
  np.testing.assert_allclose(state.x, [30.0])
  assert bool(state.valid[0])
