"""Kinematic infeasibility: the bicycle model's inverse from t-1 to t asks
for an acceleration or curvature beyond what a car can do (`docs/WAYMAX.md`).

The inverse is the dynamics package's `InvertibleBicycleModel.inverse` with
its clipping bounds lifted (a clipped action could never exceed them); the
flag is `|a| > 10.4 + 1e-3` or `|k| > 0.3 + 1e-3`. Not scored at frame 0
(no previous state); valid where the object is valid at t-1 and t.
"""

from __future__ import annotations

import jax.numpy as jnp

from cplanner_jax.sim.dynamics.base import get_frame
from cplanner_jax.sim.dynamics.bicycle import InvertibleBicycleModel
from cplanner_jax.sim.metrics.base import MetricResult, vmap_over_batch

# Waymax's feasibility limits and their tolerance.
MAX_ACCELERATION = 10.4
MAX_CURVATURE = 0.3
TOLERANCE = 1e-3

_UNCLIPPED_BICYCLE = InvertibleBicycleModel(max_accel=float('inf'),
                                            max_curvature=float('inf'))


@vmap_over_batch
def compute_kinematic_infeasibility(state, context) -> MetricResult:
  """1.0 where the step t-1 -> t is infeasible, `[..., N]`."""
  del context
  t = state.timestep
  previous = get_frame(state.sim_trajectory, jnp.maximum(t - 1, 0))
  current = get_frame(state.sim_trajectory, t)
  action = _UNCLIPPED_BICYCLE.inverse(previous, current)
  accel, curvature = action.data[..., 0], action.data[..., 1]
  infeasible = ((jnp.abs(accel) > MAX_ACCELERATION + TOLERANCE) |
                (jnp.abs(curvature) > MAX_CURVATURE + TOLERANCE))
  valid = previous.valid & current.valid & (t > 0)
  return MetricResult(
      value=jnp.where(valid, infeasible, False).astype(jnp.float32),
      valid=valid)
