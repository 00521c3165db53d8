"""Log-based progress ratio of the planning baselines (`docs/LATENTDRIVER.md`).

`L` is the arc length of the object's whole logged trajectory (all 91
frames, only valid points: the harness's jump to the origin at invalid
points is a known bug we do not copy). The object is matched to its nearest
valid logged point; `d` is the logged arc length remaining from there, and
`PR = (L - d) / L`, set to 1 where `L <= 3 m` or `d <= 3 m`. So it lies in
[0, 1] by construction, and overshooting the log's end gives 1.

Computed for every object from its own log (the evaluator reads the SDC's).
"""

from __future__ import annotations

import chex
import jax
import jax.numpy as jnp
from flax import struct

from cplanner_jax.data import datatypes
from cplanner_jax.sim.dynamics.base import get_frame
from cplanner_jax.sim.metrics.base import MetricResult, vmap_over_batch

# Below this length (total, or remaining) the ratio is 1.
MIN_LENGTH_METRES = 3.0


@struct.dataclass
class LogArcLength:
  """Arc length along each object's valid logged points.

  Attributes:
    cumulative: `[..., N, T]` metres from the first valid point to frame t
      (valid frames only; meaningless elsewhere).
    total: `[..., N]` metres, `L`.
  """

  cumulative: jax.Array
  total: jax.Array


def log_arc_length(log: datatypes.Trajectory) -> LogArcLength:
  """Arc length of `[..., N, T]` logs, skipping invalid frames."""
  valid = jnp.asarray(log.valid)
  t = jnp.arange(log.num_timesteps)
  last_valid = jax.lax.cummax(jnp.where(valid, t, -1), axis=valid.ndim - 1)
  previous = jnp.concatenate(
      [jnp.full_like(last_valid[..., :1], -1), last_valid[..., :-1]], -1)
  prev_index = jnp.maximum(previous, 0)
  px = jnp.take_along_axis(jnp.asarray(log.x), prev_index, -1)
  py = jnp.take_along_axis(jnp.asarray(log.y), prev_index, -1)
  step = jnp.hypot(log.x - px, log.y - py)
  step = jnp.where(valid & (previous >= 0), step, 0.0)
  cumulative = jnp.cumsum(step, -1).astype(jnp.float32)
  return LogArcLength(cumulative=cumulative, total=cumulative[..., -1])


def progress_ratio_at(xy: jax.Array, log: datatypes.Trajectory,
                      arc: LogArcLength) -> jax.Array:
  """Progress ratio of positions `[..., N, 2]` along their logs `[..., N, T]`.

  Returns:
    `[..., N]` float32 in [0, 1] (1 for objects never valid in the log).
  """
  chex.assert_shape(xy, (*log.shape[:-1], 2))
  dist_sq = (log.x - xy[..., 0:1])**2 + (log.y - xy[..., 1:2])**2
  dist_sq = jnp.where(log.valid, dist_sq, jnp.inf)
  nearest = jnp.argmin(dist_sq, -1)
  travelled = jnp.take_along_axis(arc.cumulative, nearest[..., None],
                                  -1)[..., 0]
  remaining = arc.total - travelled
  short = (arc.total <= MIN_LENGTH_METRES) | (remaining <= MIN_LENGTH_METRES)
  ratio = travelled / jnp.where(short, 1.0, arc.total)
  return jnp.where(short, 1.0, jnp.clip(ratio, 0.0, 1.0)).astype(jnp.float32)


@vmap_over_batch
def compute_progress(state, context) -> MetricResult:
  """Progress ratio of each object's simulated position, `[..., N]`.

  `context.log_arc_length` is the precompute; without it (None) it is
  computed from the log here.
  """
  arc = getattr(context, 'log_arc_length', None)
  if arc is None:
    arc = log_arc_length(state.log_trajectory)
  sim = get_frame(state.sim_trajectory, state.timestep)
  value = progress_ratio_at(jnp.stack([sim.x, sim.y], -1),
                            state.log_trajectory, arc)
  valid = sim.valid & jnp.any(state.log_trajectory.valid, -1)
  return MetricResult(value=jnp.where(valid, value, 0.0), valid=valid)
