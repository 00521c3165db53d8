"""Action normalisation and the expert DeltaLocal targets from the log."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cplanner_jax.data import datatypes
from cplanner_jax.models import actions
from cplanner_jax.sim.dynamics import DeltaLocal

SPACE = actions.ActionSpace()


def test_normalize_hand_values():
  raw = np.array([[-0.14, -0.35, -0.15],   # the low ends
                  [6.0, 0.35, 0.15],       # the high ends
                  [2.93, 0.175, -0.075],   # centre of dx, dy / dyaw halves
                  [0.0, 0.0, 0.0],         # standing still
                  [1.0, 0.0, 0.3]],        # dyaw twice the range
                 np.float32)
  expected = np.array([[-1, -1, -1], [1, 1, 1], [0, 0.5, -0.5],
                       [-2.93 / 3.07, 0, 0], [(1 - 2.93) / 3.07, 0, 2]],
                      np.float32)
  np.testing.assert_allclose(actions.normalize(raw), expected, atol=1e-6)
  clipped = actions.normalize(raw, clip=True)
  np.testing.assert_allclose(clipped[4], [(1 - 2.93) / 3.07, 0, 1],
                             atol=1e-6)


def test_round_trip_and_clipping():
  rng = np.random.default_rng(0)
  low, high = np.array(SPACE.low), np.array(SPACE.high)
  raw = rng.uniform(low, high, (4, 5, 3)).astype(np.float32)
  np.testing.assert_allclose(actions.denormalize(actions.normalize(raw)),
                             raw, atol=1e-6)
  wide = rng.normal(0, 3, (100, 3)).astype(np.float32)
  np.testing.assert_allclose(
      actions.normalize(actions.denormalize(wide, clip=False)), wide,
      rtol=1e-5, atol=1e-5)
  # Denormalise clips by default: never outside the ranges.
  out = np.asarray(actions.denormalize(wide))
  assert np.all(out >= low - 1e-6) and np.all(out <= high + 1e-6)
  np.testing.assert_allclose(actions.denormalize(np.float32([[5, -5, 2]])),
                             [[6.0, -0.35, 0.15]], atol=1e-6)


RESIDUAL = actions.ActionSpace(residual=True)


def test_residual_encodes_dx_relative_to_the_egos_speed():
  """At 8 m/s the constant-velocity step (0.8 m) encodes as the centre of
  the residual range; the step round-trips; dy and dyaw are unchanged."""
  raw = np.array([[0.8, 0.1, -0.05], [0.2, 0.0, 0.0]], np.float32)
  speed = np.array([8.0, 8.0], np.float32)
  encoded = np.asarray(actions.normalize(raw, RESIDUAL, ego_speed=speed))
  np.testing.assert_allclose(encoded[:, 0], [0.0, -0.6 / 0.6], atol=1e-6)
  np.testing.assert_allclose(encoded[:, 1:],
                             actions.normalize(raw, SPACE)[:, 1:], atol=1e-6)
  np.testing.assert_allclose(
      actions.denormalize(encoded, RESIDUAL, ego_speed=speed), raw,
      atol=1e-6)
  # The same residual at rest is a step of 0.8 m less.
  at_rest = actions.denormalize(encoded, RESIDUAL, ego_speed=0.0)
  np.testing.assert_allclose(at_rest[:, 0], [0.0, -0.14], atol=1e-6)


def test_residual_clips_the_residual_then_the_executed_step():
  """A residual beyond its range is clipped to it; the executed dx (speed
  added back) to dx's own range: at rest a braking residual cannot
  reverse beyond -0.14 m per step."""
  encoded = np.array([[-2.0, 0.0, 0.0], [3.0, 0.0, 0.0]], np.float32)
  moving = actions.denormalize(encoded, RESIDUAL, ego_speed=10.0)
  np.testing.assert_allclose(moving[:, 0], [1.0 - 0.6, 1.0 + 0.6],
                             atol=1e-6)
  at_rest = actions.denormalize(encoded, RESIDUAL, ego_speed=0.0)
  np.testing.assert_allclose(at_rest[:, 0], [-0.14, 0.6], atol=1e-6)
  fast = actions.denormalize(encoded[1:], RESIDUAL, ego_speed=59.0)
  np.testing.assert_allclose(fast[:, 0], [6.0], atol=1e-6)


def test_residual_needs_the_speed_and_a_valid_range():
  with pytest.raises(ValueError, match='ego_speed'):
    actions.normalize(np.zeros((1, 3)), RESIDUAL)
  with pytest.raises(ValueError, match='ego_speed'):
    actions.denormalize(np.zeros((1, 3)), RESIDUAL)
  with pytest.raises(ValueError, match='residual_range'):
    actions.ActionSpace(residual=True, residual_range=(0.5, -0.5))
  # Off, the speed is ignored: the absolute encoding bit for bit.
  raw = np.array([[0.8, 0.1, -0.05]], np.float32)
  np.testing.assert_array_equal(actions.normalize(raw, SPACE, ego_speed=8.0),
                                actions.normalize(raw, SPACE))


def test_flatten_and_space():
  chunk = jnp.arange(24.0).reshape(2, 4, 3)
  flat = actions.flatten(chunk)
  assert flat.shape == (2, 12)
  np.testing.assert_array_equal(flat[0, 3:6], [3, 4, 5])  # step-major
  np.testing.assert_array_equal(actions.unflatten(flat), chunk)
  assert actions.ActionSpace(horizon=4).dim == 12
  assert actions.SIGMA_DATA == 0.5
  with pytest.raises(ValueError, match='high > low'):
    actions.ActionSpace(low=(1, 0, 0), high=(0, 1, 1))


def _log(poses, valid=None, num_objects=3, sdc=1):
  """A `[N, T]` log whose object `sdc` follows `poses [T, 3]`; the others
  are random."""
  rng = np.random.default_rng(0)
  num_frames = len(poses)
  traj = datatypes.Trajectory.zeros((num_objects, num_frames))
  fields = {n: np.array(getattr(traj, n)) for n in ('x', 'y', 'yaw',
                                                    'valid')}
  fields['x'][:] = rng.normal(size=(num_objects, num_frames))
  fields['y'][:] = rng.normal(size=(num_objects, num_frames))
  fields['yaw'][:] = rng.uniform(-3, 3, (num_objects, num_frames))
  fields['valid'][:] = True
  fields['x'][sdc], fields['y'][sdc] = poses[:, 0], poses[:, 1]
  fields['yaw'][sdc] = datatypes.wrap_yaw(poses[:, 2])
  if valid is not None:
    fields['valid'][sdc] = valid
  return traj.replace(**{k: jnp.asarray(v) for k, v in fields.items()})


def _straight_line(num_frames=91, speed=10.0, yaw=0.3):
  k = np.arange(num_frames)
  step = speed * 0.1
  return np.stack([10 + step * k * np.cos(yaw), -5 + step * k * np.sin(yaw),
                   np.full(num_frames, yaw)], -1).astype(np.float32)


def test_expert_targets_on_a_straight_line():
  log = _log(_straight_line())
  targets, mask = actions.expert_action_targets(log, 1, 10, horizon=5)
  assert targets.shape == (5, 3) and mask.shape == (5,)
  np.testing.assert_allclose(targets, np.tile([1.0, 0, 0], (5, 1)),
                             atol=2e-5)
  assert bool(jnp.all(mask))


def test_expert_targets_are_masked_past_the_end_of_the_log():
  log = _log(_straight_line())
  targets, mask = actions.expert_action_targets(log, 1, 88, horizon=5)
  # Steps 88->89 and 89->90 exist; 90->91 and later are past frame 90.
  np.testing.assert_array_equal(mask, [True, True, False, False, False])
  np.testing.assert_allclose(targets[:2], [[1, 0, 0], [1, 0, 0]], atol=2e-5)
  np.testing.assert_array_equal(targets[2:], 0)


def test_expert_targets_are_masked_at_invalid_frames():
  valid = np.ones(91, bool)
  valid[50] = False
  log = _log(_straight_line(), valid=valid)
  targets, mask = actions.expert_action_targets(log, 1, 48, horizon=4)
  np.testing.assert_array_equal(mask, [True, False, False, True])
  np.testing.assert_array_equal(targets[1:3], 0)


def test_expert_targets_chain_each_step_from_the_logged_pose():
  """A log built by composing the same local step (1, 0.2, 0.05) frame after
  frame: every target is that step, in the frame of its own start pose (a
  target relative to frame t alone would rotate with the heading)."""
  step = np.array([1.0, 0.2, 0.05])
  poses = [np.array([3.0, -2.0, 3.0])]  # passes yaw = pi after 3 frames
  for _ in range(90):
    x, y, yaw = poses[-1]
    c, s = np.cos(yaw), np.sin(yaw)
    poses.append(np.array([x + c * step[0] - s * step[1],
                           y + s * step[0] + c * step[1], yaw + step[2]]))
  log = _log(np.array(poses, np.float32))
  targets, mask = actions.expert_action_targets(log, 1, 0, horizon=8)
  assert bool(jnp.all(mask))
  np.testing.assert_allclose(targets, np.tile(step, (8, 1)), atol=1e-4)
  # The same as the simulator's own DeltaLocal inverse, frame by frame.
  frame = lambda t: jax.tree.map(lambda a: a[1, t], log)
  for k in range(8):
    expected = DeltaLocal().inverse(frame(k), frame(k + 1)).data
    np.testing.assert_allclose(targets[k], expected, atol=1e-6)


def test_expert_targets_batched():
  line = _log(_straight_line(), sdc=1)
  other = _log(_straight_line(speed=5.0, yaw=-1.0), sdc=2)
  log = jax.tree.map(lambda a, b: jnp.stack([a, b]), line, other)
  targets, mask = actions.expert_action_targets(
      log, jnp.array([1, 2]), jnp.array([10, 89]), horizon=3)
  assert targets.shape == (2, 3, 3)
  np.testing.assert_array_equal(mask, [[True] * 3, [True, False, False]])
  np.testing.assert_allclose(targets[0], np.tile([1.0, 0, 0], (3, 1)),
                             atol=2e-5)
  np.testing.assert_allclose(targets[1, 0], [0.5, 0, 0], atol=2e-5)
