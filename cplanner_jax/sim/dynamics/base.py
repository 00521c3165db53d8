"""The dynamics interface, the `Action` pytree and the shared update rule.

A dynamics model maps an action and the objects' current state to their
next state (`forward`) and back (`inverse`). States at one frame are
`Trajectory` pytrees without the time axis: every field `[..., N]`.

The shared update rule (`docs/WAYMAX.md`) turns those per-object updates into the
next frame of the simulated trajectory: objects not controlled take the log
at t+1, controlled objects that exist take their update.
"""

from __future__ import annotations

import abc
from typing import Any

import chex
import jax
import jax.numpy as jnp
from flax import struct

from cplanner_jax.data import datatypes

DT = datatypes.TIME_STEP_SECONDS

# Fields a dynamics model writes; all others pass through unchanged.
STATE_FIELDS = ('x', 'y', 'yaw', 'vel_x', 'vel_y')
_FLOAT_FIELDS = ('x', 'y', 'z', 'vel_x', 'vel_y', 'yaw', 'length', 'width',
                 'height')


@struct.dataclass
class Action:
  """An action per object (or for the ego alone).

  Attributes:
    data: `[..., D]` float32, the model's action vector.
    valid: `[..., 1]` bool.
    info: what a policy reports beside its action (a planner's candidate
      plans), or None; dynamics ignore it and a rollout stacks it over
      time with the actions.
  """

  data: Any
  valid: Any
  info: Any = None

  @classmethod
  def create(cls, data, valid=None, info=None) -> 'Action':
    data = jnp.asarray(data, jnp.float32)
    if valid is None:
      valid = jnp.ones(data.shape[:-1] + (1,), bool)
    valid = jnp.asarray(valid, bool)
    if valid.shape == data.shape[:-1]:
      valid = valid[..., None]
    chex.assert_shape(valid, data.shape[:-1] + (1,))
    return cls(data=data, valid=valid, info=info)


class DynamicsModel(abc.ABC):
  """Forward / inverse interface shared by every model.

  Subclasses are frozen dataclasses (hashable: usable as static arguments).
  """

  action_dim: int = 0

  @abc.abstractmethod
  def forward(self, action: Action, current: datatypes.Trajectory
              ) -> datatypes.Trajectory:
    """Next state `[..., N]` (fields of `STATE_FIELDS` updated).

    Args:
      action: data `[..., N, D]`, valid `[..., N, 1]`.
      current: `[..., N]` states at the current frame.

    Returns:
      `[..., N]` with valid = current.valid & action.valid; other fields are
      those of `current`.
    """

  @abc.abstractmethod
  def inverse(self, current: datatypes.Trajectory,
              next_state: datatypes.Trajectory) -> Action:
    """The action `[..., N, D]` taking `current` to `next_state` (`[..., N]`);
    valid where both are valid."""

  def action_bounds(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """(low, high) per action dimension; inf where unbounded."""
    inf = float('inf')
    return (-inf,) * self.action_dim, (inf,) * self.action_dim


def replace_state(current: datatypes.Trajectory, action: Action, *, x, y, yaw,
                  vel_x, vel_y) -> datatypes.Trajectory:
  """`current` with the five state fields replaced and valid masked."""
  valid = current.valid & action.valid[..., 0]
  return current.replace(
      x=x.astype(jnp.float32), y=y.astype(jnp.float32),
      yaw=datatypes.wrap_yaw(yaw).astype(jnp.float32),
      vel_x=vel_x.astype(jnp.float32), vel_y=vel_y.astype(jnp.float32),
      valid=valid)


def pair_valid(current: datatypes.Trajectory,
               next_state: datatypes.Trajectory):
  """`[..., N, 1]` validity of an inverse action."""
  return (current.valid & next_state.valid)[..., None]


def materialize(*arrays):
  """Returns `arrays` (same shape, float32) computed once, as a fusion root.

  XLA would otherwise fuse cheap-looking producers (a frame's dynamic slice,
  trigonometry) into a bigger consumer loop, e.g. the N x N pair loop of the
  IDM lead search, and recompute them for every element; a product with the
  identity matrix is not fused, and is exact. (`lax.optimization_barrier` is
  dropped by the CPU compiler.)
  """
  stacked = jnp.stack([jnp.asarray(a, jnp.float32) for a in arrays], -1)
  eye = jnp.eye(len(arrays), dtype=jnp.float32)
  out = jnp.einsum('...k,kl->...l', stacked, eye,
                   precision=jax.lax.Precision.HIGHEST)
  return tuple(out[..., i] for i in range(len(arrays)))


def materialize_frame(frame: datatypes.Trajectory) -> datatypes.Trajectory:
  """`materialize` for the float fields and valid flag of a `[..., N]` frame
  (so that the in-place write of the next frame does not wait on reads of
  the trajectory it overwrites)."""
  names = _FLOAT_FIELDS + ('valid',)
  values = materialize(*(getattr(frame, n) for n in names))
  out = dict(zip(names, values))
  out['valid'] = out['valid'] > 0.5
  return frame.replace(**out)


def get_frame(traj: datatypes.Trajectory, timestep) -> datatypes.Trajectory:
  """Frame `timestep` of `[..., N, T]` as `[..., N]`.

  `timestep` is a scalar (fast dynamic slice) or `[...]` (per batch element).
  """
  timestep = jnp.asarray(timestep, jnp.int32)
  if timestep.ndim == 0:
    return jax.tree.map(
        lambda a: jax.lax.dynamic_index_in_dim(a, timestep, -1, False), traj)
  index = timestep[..., None, None]
  return jax.tree.map(
      lambda a: jnp.take_along_axis(
          a, jnp.broadcast_to(index, a.shape[:-1] + (1,)), -1)[..., 0], traj)


def set_frame(traj: datatypes.Trajectory, timestep,
              frame: datatypes.Trajectory) -> datatypes.Trajectory:
  """Writes `[..., N]` `frame` into frame `timestep` of `[..., N, T]`."""
  timestep = jnp.asarray(timestep, jnp.int32)
  if timestep.ndim == 0:
    return jax.tree.map(
        lambda a, f: jax.lax.dynamic_update_index_in_dim(
            a, f.astype(a.dtype), timestep, -1), traj, frame)
  hit = jnp.arange(traj.num_timesteps) == timestep[..., None, None]
  return jax.tree.map(
      lambda a, f: jnp.where(hit, f[..., None].astype(a.dtype), a), traj,
      frame)


def mask_invalid(frame: datatypes.Trajectory) -> datatypes.Trajectory:
  """Fills the float state fields of invalid objects with -1 (the data
  convention), keeping box sizes."""
  fill = lambda a: jnp.where(frame.valid, a, jnp.asarray(-1, a.dtype))
  return frame.replace(x=fill(frame.x), y=fill(frame.y), z=fill(frame.z),
                       vel_x=fill(frame.vel_x), vel_y=fill(frame.vel_y),
                       yaw=fill(frame.yaw))


def apply_update(sim_trajectory: datatypes.Trajectory,
                 log_trajectory: datatypes.Trajectory, timestep,
                 update: datatypes.Trajectory, is_controlled,
                 allow_new_objects=True,
                 first_sim_frame: int = 0) -> datatypes.Trajectory:
  """The shared update rule: writes frame `timestep + 1`.

  * Objects not controlled take the log at t+1. Their valid flag is the
    log's at t+1, and also the current one unless `allow_new_objects`
    (for that object).
  * Controlled objects that exist (valid now) take `update`, whose valid flag
    is the current one masked by their action's.
  * A controlled object that does not exist takes the log like an
    uncontrolled one, unless the simulation removed it (it was valid at a
    frame >= `first_sim_frame`), so an object removed at the end of its
    route does not come back, while one that is only missing from the log
    (a gap in the warm-up frames) appears when its log does.

  Timestamps come from the log. Invalid entries are filled with -1.

  Args:
    sim_trajectory: `[..., N, T]`.
    log_trajectory: `[..., N, T]`.
    timestep: scalar or `[...]` int, the current frame t.
    update: `[..., N]` next states of the controlled objects.
    is_controlled: `[..., N]` bool.
    allow_new_objects: a static bool for every object, or `[..., N]` bool
      per object: which objects invalid now may appear (see above).
    first_sim_frame: the frame the simulation started from (frames before
      it are copies of the log); `env` passes `CURRENT_TIME_INDEX`.

  Returns:
    `sim_trajectory` with frame t+1 written.
  """
  chex.assert_equal_shape([update.x, is_controlled])
  current = get_frame(sim_trajectory, timestep)
  log_next = get_frame(log_trajectory, jnp.asarray(timestep) + 1)
  exists = is_controlled & current.valid
  if isinstance(allow_new_objects, bool) and not allow_new_objects:
    log_valid = log_next.valid & current.valid
  else:
    simulated = jnp.arange(sim_trajectory.num_timesteps) >= first_sim_frame
    removed = jnp.any(sim_trajectory.valid & simulated, axis=-1)
    may_appear = jnp.asarray(allow_new_objects, bool) & (
        ~is_controlled | ~removed)
    log_valid = log_next.valid & (current.valid | may_appear)

  def pick(name):
    ours = getattr(update, name) if name in STATE_FIELDS else getattr(
        current, name)
    return jnp.where(exists, ours, getattr(log_next, name))

  frame = log_next.replace(
      **{name: pick(name) for name in _FLOAT_FIELDS},
      valid=jnp.where(exists, update.valid, log_valid),
      timestamp_micros=log_next.timestamp_micros)
  return set_frame(sim_trajectory, jnp.asarray(timestep) + 1,
                   mask_invalid(frame))
