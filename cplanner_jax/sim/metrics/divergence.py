"""Log divergence: planar distance between the simulated and logged
positions at the current frame; valid where both are valid (`docs/WAYMAX.md`)."""

from __future__ import annotations

import jax.numpy as jnp

from cplanner_jax.sim.dynamics.base import get_frame
from cplanner_jax.sim.metrics.base import MetricResult, vmap_over_batch


@vmap_over_batch
def compute_log_divergence(state, context) -> MetricResult:
  """Metres, `[..., N]`."""
  del context
  sim = get_frame(state.sim_trajectory, state.timestep)
  log = get_frame(state.log_trajectory, state.timestep)
  valid = sim.valid & log.valid
  dist = jnp.hypot(sim.x - log.x, sim.y - log.y)
  return MetricResult(value=jnp.where(valid, dist, 0.0).astype(jnp.float32),
                      valid=valid)
