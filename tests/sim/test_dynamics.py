"""Dynamics models: hand-computed forward values, inverse round trips, and
the shared update rule."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cplanner_jax.data import datatypes
from cplanner_jax.sim import dynamics
from cplanner_jax.sim.dynamics import base


def _state(x, y, yaw, vel_x, vel_y, valid=True):
  """A `[N]` one-frame state from per-object lists."""
  arr = lambda v: jnp.asarray(np.atleast_1d(v), jnp.float32)
  x = arr(x)
  return datatypes.Trajectory(
      x=x, y=arr(y), z=jnp.zeros_like(x), vel_x=arr(vel_x), vel_y=arr(vel_y),
      yaw=arr(yaw), valid=jnp.broadcast_to(jnp.asarray(valid), x.shape),
      timestamp_micros=jnp.zeros(x.shape, jnp.int32),
      length=jnp.full_like(x, 4.0), width=jnp.full_like(x, 2.0),
      height=jnp.full_like(x, 1.5))


def _action(*rows, valid=True):
  return base.Action.create(jnp.asarray(rows, jnp.float32),
                            jnp.full((len(rows), 1), valid))


def test_delta_global_forward_hand_values():
  out = dynamics.DeltaGlobal().forward(
      _action([0.5, -0.25, 0.125]), _state(1.0, 2.0, 0.5, 0.0, 0.0))
  np.testing.assert_allclose(out.x, [1.5])
  np.testing.assert_allclose(out.y, [1.75])
  np.testing.assert_allclose(out.yaw, [0.625])
  np.testing.assert_allclose(out.vel_x, [5.0], rtol=1e-6)
  np.testing.assert_allclose(out.vel_y, [-2.5], rtol=1e-6)
  assert bool(out.valid[0])


def test_delta_global_wraps_yaw_and_does_not_clip_forward():
  out = dynamics.DeltaGlobal().forward(
      _action([10.0, 0.0, 0.2]), _state(0.0, 0.0, 3.1, 0.0, 0.0))
  np.testing.assert_allclose(out.x, [10.0])  # beyond the inverse's +-6
  np.testing.assert_allclose(out.yaw, [3.3 - 2 * np.pi], atol=1e-6)


def test_delta_global_inverse_clips_and_wraps():
  action = dynamics.DeltaGlobal().inverse(
      _state(0.0, 0.0, 3.0, 0.0, 0.0), _state(10.0, -8.0, -3.0, 0.0, 0.0))
  np.testing.assert_allclose(action.data[0],
                             [6.0, -6.0, 2 * np.pi - 6.0], atol=1e-6)


def test_delta_local_forward_rotates_by_yaw():
  out = dynamics.DeltaLocal().forward(
      _action([1.0, 0.5, -0.1]), _state(3.0, 4.0, np.pi / 2, 0.0, 0.0))
  # Forward 1 m along +y and 0.5 m to the left, i.e. along -x.
  np.testing.assert_allclose(out.x, [2.5], atol=1e-6)
  np.testing.assert_allclose(out.y, [5.0], atol=1e-6)
  np.testing.assert_allclose(out.yaw, [np.pi / 2 - 0.1], atol=1e-6)
  np.testing.assert_allclose(out.vel_x, [-5.0], atol=1e-5)
  np.testing.assert_allclose(out.vel_y, [10.0], atol=1e-5)


def test_delta_local_inverse_hand_values():
  action = dynamics.DeltaLocal().inverse(
      _state(0.0, 0.0, np.pi / 2, 0.0, 0.0),
      _state(-0.5, 2.0, np.pi / 2 + 0.25, 0.0, 0.0))
  np.testing.assert_allclose(action.data[0], [2.0, 0.5, 0.25], atol=1e-6)


def test_bicycle_forward_hand_values():
  # v = 10 m/s along yaw 0, a = 2, k = 0.1, dt = 0.1.
  out = dynamics.InvertibleBicycleModel().forward(
      _action([2.0, 0.1]), _state(1.0, 1.0, 0.0, 10.0, 0.0))
  np.testing.assert_allclose(out.x, [1.0 + 1.0 + 0.01], rtol=1e-6)
  np.testing.assert_allclose(out.y, [1.0], rtol=1e-6)
  yaw = 0.1 * (1.0 + 0.01)
  np.testing.assert_allclose(out.yaw, [yaw], rtol=1e-6)
  np.testing.assert_allclose(out.vel_x, [10.2 * np.cos(yaw)], rtol=1e-6)
  np.testing.assert_allclose(out.vel_y, [10.2 * np.sin(yaw)], rtol=1e-5)


def test_bicycle_inverse_zero_curvature_when_slow_and_clips():
  model = dynamics.InvertibleBicycleModel()
  # Slow (0.5 m/s) and turning: k = 0; accelerating by 1 m/s in 0.1 s = 10
  # m/s^2, clipped to 6.
  action = model.inverse(_state(0.0, 0.0, 0.0, 0.5, 0.0),
                         _state(0.05, 0.0, 0.3, 1.5 * np.cos(0.3),
                                1.5 * np.sin(0.3)))
  np.testing.assert_allclose(action.data[0], [6.0, 0.0], atol=1e-5)
  # Sharp turn at speed: curvature clipped to 0.3.
  action = model.inverse(_state(0.0, 0.0, 0.0, 10.0, 0.0),
                         _state(1.0, 0.0, 0.0, 10 * np.cos(1.0),
                                10 * np.sin(1.0)))
  np.testing.assert_allclose(action.data[0], [0.0, 0.3], atol=1e-5)


@pytest.mark.parametrize('name', ['delta_local', 'delta_global', 'bicycle',
                                  'state'])
def test_inverse_of_forward_recovers_the_action(name):
  rng = np.random.default_rng(0)
  n = 64
  state = _state(rng.uniform(-100, 100, n), rng.uniform(-100, 100, n),
                 rng.uniform(-np.pi, np.pi, n), 0, 0)
  speed = rng.uniform(1.0, 20.0, n)
  state = state.replace(vel_x=jnp.asarray(speed * np.cos(state.yaw)),
                        vel_y=jnp.asarray(speed * np.sin(state.yaw)))
  model = dynamics.get_dynamics(name)
  if name == 'bicycle':
    data = np.stack([rng.uniform(-5, 5, n), rng.uniform(-0.25, 0.25, n)], -1)
  elif name == 'state':
    data = rng.uniform(-50, 50, (n, 5))
    data[:, 2] = rng.uniform(-np.pi, np.pi, n)
  else:
    data = np.stack([rng.uniform(-5, 5, n), rng.uniform(-2, 2, n),
                     rng.uniform(-0.5, 0.5, n)], -1)
  action = base.Action.create(data)
  nxt = model.forward(action, state)
  back = model.inverse(state, nxt)
  np.testing.assert_allclose(back.data, data, atol=2e-4)
  assert bool(jnp.all(back.valid))
  # And forward(inverse(.)) lands on the same next position.
  again = model.forward(back, state)
  np.testing.assert_allclose(again.x, nxt.x, atol=1e-3)
  np.testing.assert_allclose(again.y, nxt.y, atol=1e-3)


def test_invalid_action_or_state_gives_invalid_result():
  model = dynamics.DeltaGlobal()
  out = model.forward(_action([1, 0, 0], valid=False),
                      _state(0.0, 0.0, 0.0, 0.0, 0.0))
  assert not bool(out.valid[0])
  action = model.inverse(_state(0.0, 0.0, 0.0, 0.0, 0.0, valid=False),
                         _state(1.0, 0.0, 0.0, 0.0, 0.0))
  assert not bool(action.valid[0, 0])


def _traj(num_objects, num_frames, valid):
  """`[N, T]` trajectory with x = 100 * object + frame, valid as given."""
  x = (100.0 * np.arange(num_objects)[:, None] +
       np.arange(num_frames)[None]).astype(np.float32)
  valid = np.asarray(valid, bool)
  fill = lambda a: jnp.asarray(np.where(valid, a, -1), jnp.float32)
  return datatypes.Trajectory(
      x=fill(x), y=fill(np.zeros_like(x)), z=fill(np.zeros_like(x)),
      vel_x=fill(np.ones_like(x)), vel_y=fill(np.zeros_like(x)),
      yaw=fill(np.zeros_like(x)), valid=jnp.asarray(valid),
      timestamp_micros=jnp.asarray(
          np.broadcast_to(np.arange(num_frames) * 7, x.shape), jnp.int32),
      length=jnp.full(x.shape, 4.0), width=jnp.full(x.shape, 2.0),
      height=jnp.full(x.shape, 1.5))


def test_update_rule_semantics():
  # Objects: 0 controlled & valid; 1 uncontrolled (log valid at t+1);
  # 2 uncontrolled, log invalid at t+1; 3 controlled, appears in the log at
  # t+1; 4 uncontrolled, appears at t+1; 5 controlled, was valid before t
  # (removed) and valid in the log at t+1.
  t, num_t = 2, 5
  log_valid = np.ones((6, num_t), bool)
  log_valid[2, t + 1] = False
  log_valid[3, :t + 1] = False
  log_valid[4, :t + 1] = False
  log = _traj(6, num_t, log_valid)
  sim_valid = log_valid.copy()
  sim_valid[:, t + 1:] = False
  sim_valid[5, t] = False  # removed at t
  sim = _traj(6, num_t, sim_valid)
  update = base.get_frame(sim, t).replace(
      x=jnp.full(6, 7.0, jnp.float32), valid=jnp.asarray(sim_valid[:, t]))
  controlled = jnp.asarray([True, False, False, True, False, True])

  out = base.apply_update(sim, log, t, update, controlled, True)
  nxt = base.get_frame(out, t + 1)
  np.testing.assert_array_equal(nxt.valid, [True, True, False, True, True,
                                            False])
  # Controlled & existing: the update; others: the log at t+1; invalid: -1.
  np.testing.assert_allclose(nxt.x, [7.0, 103.0, -1.0, 303.0, 403.0, -1.0])
  np.testing.assert_array_equal(nxt.timestamp_micros, [21] * 6)
  # Earlier frames untouched.
  np.testing.assert_allclose(out.x[:, :t + 1], sim.x[:, :t + 1])

  strict = base.get_frame(
      base.apply_update(sim, log, t, update, controlled, False), t + 1)
  np.testing.assert_array_equal(strict.valid, [True, True, False, False,
                                               False, False])
  # Object 5 was valid only before the simulation started (frame t): a gap
  # in the log, not a removal, so it appears with its log at t+1.
  started = base.get_frame(
      base.apply_update(sim, log, t, update, controlled, True,
                        first_sim_frame=t), t + 1)
  np.testing.assert_array_equal(started.valid, [True, True, False, True, True,
                                                True])
  np.testing.assert_allclose(started.x, [7.0, 103.0, -1.0, 303.0, 403.0,
                                         503.0])
  # Per object: only object 4 (uncontrolled) may appear; 3 (controlled,
  # never valid) stays out as under the strict rule.
  per_object = base.get_frame(
      base.apply_update(sim, log, t, update, controlled,
                        jnp.asarray([False, False, False, False, True,
                                     True])), t + 1)
  np.testing.assert_array_equal(per_object.valid, [True, True, False, False,
                                                   True, False])


def test_get_and_set_frame_batched_timesteps():
  traj = jax.tree.map(lambda a: jnp.stack([a, a + 1]),
                      _traj(3, 6, np.ones((3, 6), bool)))
  frame = base.get_frame(traj, jnp.asarray([1, 4]))
  np.testing.assert_allclose(frame.x, [[1, 101, 201], [5, 105, 205]])
  out = base.set_frame(traj, jnp.asarray([0, 2]),
                       frame.replace(x=jnp.zeros((2, 3))))
  np.testing.assert_allclose(out.x[0, :, 0], 0)
  np.testing.assert_allclose(out.x[1, :, 2], 0)
  np.testing.assert_allclose(out.x[1, :, 0], traj.x[1, :, 0])
