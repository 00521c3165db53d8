"""DeltaLocal: (dx, dy, dyaw) in the object's own frame (the planners'
"waypoint" action, `docs/LATENTDRIVER.md`)."""

from __future__ import annotations

import dataclasses

import jax.numpy as jnp

from cplanner_jax.data import datatypes
from cplanner_jax.sim import geometry
from cplanner_jax.sim.dynamics import base


@dataclasses.dataclass(frozen=True)
class DeltaLocal(base.DynamicsModel):
  """DeltaGlobal with (dx, dy) rotated by the current yaw.

  The inverse rotates the global displacement by -yaw, then clips dx, dy to
  `max_delta` and wraps dyaw.
  """

  max_delta: float = 6.0
  dt: float = base.DT
  action_dim = 3

  def forward(self, action, current):
    delta = geometry.rotate(action.data[..., :2], current.yaw)
    dx, dy = delta[..., 0], delta[..., 1]
    return base.replace_state(current, action, x=current.x + dx,
                              y=current.y + dy,
                              yaw=current.yaw + action.data[..., 2],
                              vel_x=dx / self.dt, vel_y=dy / self.dt)

  def inverse(self, current, next_state):
    delta = jnp.stack([next_state.x - current.x, next_state.y - current.y], -1)
    local = jnp.clip(geometry.rotate(delta, -current.yaw), -self.max_delta,
                     self.max_delta)
    dyaw = datatypes.wrap_yaw(next_state.yaw - current.yaw)
    return base.Action(
        data=jnp.concatenate([local, dyaw[..., None]], -1).astype(jnp.float32),
        valid=base.pair_valid(current, next_state))

  def action_bounds(self):
    return ((-self.max_delta, -self.max_delta, -jnp.pi),
            (self.max_delta, self.max_delta, jnp.pi))
