"""Overlap: does an object's box overlap any other valid object's box.

Semantics (`docs/WAYMAX.md`): boxes `(x, y, length, width, yaw)` at the current
frame, strict separating-axis test (`geometry.pairwise_boxes_overlap`, the
all-pairs form of `geometry.boxes_overlap`: touching edges do not overlap),
self-pairs excluded, pairs masked by the *other* object's validity; valid =
the object's own valid flag (the value is 0 where invalid).
"""

from __future__ import annotations

import jax.numpy as jnp

from cplanner_jax.sim import geometry
from cplanner_jax.sim.dynamics.base import get_frame
from cplanner_jax.sim.metrics.base import MetricResult, vmap_over_batch
from cplanner_jax.sim.metrics.offroad import object_boxes


@vmap_over_batch
def compute_overlap(state, context) -> MetricResult:
  """1.0 where the object overlaps any other valid object, `[..., N]`."""
  del context
  frame = get_frame(state.sim_trajectory, state.timestep)
  boxes = object_boxes(frame)  # [N, 5]
  pairs = geometry.pairwise_boxes_overlap(boxes)
  n = boxes.shape[0]
  pairs &= frame.valid[None, :] & ~jnp.eye(n, dtype=bool)
  value = jnp.any(pairs, -1) & frame.valid
  return MetricResult(value=value.astype(jnp.float32), valid=frame.valid)
