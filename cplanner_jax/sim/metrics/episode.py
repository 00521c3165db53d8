"""Episode aggregation: what the planning papers report per episode.

Waymax returns per-step metrics only; the planning harness
(`docs/LATENTDRIVER.md`) aggregates them. A rollout's metrics have `S + 1`
entries along their time axis (the state before each of the `S` steps, then
the final state); only the first `S` (frames 10..89) are scored:
  * off-road / collision: 1 if the SDC is off-road / overlaps at any scored
    step;
  * progress: the ratio at the last scored step where the SDC is valid;
  * AR@x: progress exceeded x at some scored step and the episode had
    neither off-road nor collision; mAR = mean over the thresholds.
Intention classes come from the SDC's logged path (a heading heuristic,
thresholds below; the harness does not document its exact rule).
"""

from __future__ import annotations

from typing import Mapping

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from cplanner_jax.data import datatypes
from cplanner_jax.sim.metrics.base import MetricResult

ARRIVAL_THRESHOLDS = (0.75, 0.8, 0.85, 0.9, 0.95)

INTENTIONS = ('straight', 'left', 'right', 'u_turn', 'stationary')
# The SDC's log is "stationary" if its path is shorter than this (metres).
STATIONARY_MAX_LENGTH = 2.0
# Net heading change along the logged path (degrees): below TURN it goes
# straight, above U_TURN it makes a U-turn; positive is a left turn.
TURN_MIN_DEGREES = 30.0
U_TURN_MIN_DEGREES = 135.0


@struct.dataclass
class EpisodeResult:
  """Per-episode aggregates, `[...]` (the batch dims).

  Attributes:
    off_road, collision: bool, at any scored step.
    progress: float32, progress ratio at the last valid scored step.
    arrival: `[..., len(ARRIVAL_THRESHOLDS)]` bool.
    mean_arrival: float32, mAR of the episode.
  """

  off_road: jax.Array
  collision: jax.Array
  progress: jax.Array
  arrival: jax.Array
  mean_arrival: jax.Array


def select_object(result: MetricResult, index) -> MetricResult:
  """`[..., S, N]` result -> `[..., S]`, the object `index` (`[...]` int)."""
  index = jnp.asarray(index)[..., None, None]

  def take(a):
    idx = jnp.broadcast_to(index, a.shape[:-1] + (1,))
    return jnp.take_along_axis(a, idx, -1)[..., 0]

  return jax.tree.map(take, result)


def summarize_episode(sdc_metrics: Mapping[str, MetricResult],
                      thresholds=ARRIVAL_THRESHOLDS) -> EpisodeResult:
  """Aggregates the SDC's per-step metrics `[..., S + 1]` into an episode.

  Args:
    sdc_metrics: needs 'offroad', 'overlap' and 'progress'.
    thresholds: the AR@x thresholds.
  """
  scored = lambda r: jax.tree.map(lambda a: a[..., :-1], r)
  flag = lambda r: jnp.any(r.valid & (r.value > 0), -1)
  off_road = flag(scored(sdc_metrics['offroad']))
  collision = flag(scored(sdc_metrics['overlap']))
  prog = scored(sdc_metrics['progress'])
  steps = prog.value.shape[-1]
  last_valid = jnp.max(jnp.where(prog.valid, jnp.arange(steps), -1), -1)
  final = jnp.take_along_axis(prog.value, jnp.maximum(last_valid, 0)[..., None],
                              -1)[..., 0]
  final = jnp.where(last_valid >= 0, final, 0.0)
  best = jnp.max(jnp.where(prog.valid, prog.value, -jnp.inf), -1)
  clean = ~off_road & ~collision
  arrival = (best[..., None] > jnp.asarray(thresholds)) & clean[..., None]
  return EpisodeResult(off_road=off_road, collision=collision,
                       progress=final.astype(jnp.float32), arrival=arrival,
                       mean_arrival=jnp.mean(arrival.astype(jnp.float32), -1))


def intention_class(xy, yaw, valid) -> np.ndarray:
  """Intention of logged paths, as an index into `INTENTIONS`.

  Args:
    xy: `[..., T, 2]` logged positions (NumPy or JAX).
    yaw: `[..., T]` logged headings.
    valid: `[..., T]`.

  Returns:
    `[...]` int32 NumPy array.
  """
  xy, yaw, valid = np.asarray(xy), np.asarray(yaw), np.asarray(valid, bool)
  out = np.empty(valid.shape[:-1], np.int32)
  for index in np.ndindex(out.shape):
    v = valid[index]
    p, h = xy[index][v], yaw[index][v]
    length = np.sum(np.linalg.norm(np.diff(p, axis=0), axis=-1))
    if len(p) < 2 or length < STATIONARY_MAX_LENGTH:
      out[index] = INTENTIONS.index('stationary')
      continue
    turn = np.degrees(np.sum(datatypes.wrap_yaw(np.diff(h))))
    if abs(turn) >= U_TURN_MIN_DEGREES:
      name = 'u_turn'
    elif turn >= TURN_MIN_DEGREES:
      name = 'left'
    elif turn <= -TURN_MIN_DEGREES:
      name = 'right'
    else:
      name = 'straight'
    out[index] = INTENTIONS.index(name)
  return out


def sdc_intention(log: datatypes.Trajectory, sdc_index) -> np.ndarray:
  """`intention_class` of the SDC of `[..., N, T]` logs."""
  log = jax.tree.map(np.asarray, log)
  idx = np.asarray(sdc_index)[..., None, None]
  take = lambda a: np.take_along_axis(a, np.broadcast_to(
      idx, a.shape[:-2] + (1, a.shape[-1])), -2)[..., 0, :]
  xy = np.stack([take(log.x), take(log.y)], -1)
  return intention_class(xy, take(log.yaw), take(log.valid))
