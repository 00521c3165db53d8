"""IDM route policy for the non-ego objects (`docs/WAYMAX.md`).

Each controlled object follows its own logged path at a speed set by the
Intelligent Driver Model, braking for the first object found in 11 copies of
its box laid every metre ahead of it.

Lead search. Copying the box k metres along the agent's heading and running
the separating-axis test against every other box costs 11 x N^2 SATs per
step. In the agent's frame, the projection of a copy shifted by d onto any of
the four SAT axes moves linearly in d, so the shifts for which the strict
overlap condition holds on an axis form one open interval and their
intersection over the four axes is one open interval (d_lo, d_hi). The first
colliding copy is then the smallest k in 0..10 with d_lo < k < d_hi: one
closed-form N^2 pass, exactly the brute-force answer (`tests/sim/test_agents.py`
checks it against `geometry.boxes_overlap` on 11 copies).
"""

from __future__ import annotations

from typing import Any

import chex
import jax.numpy as jnp
from flax import struct

from cplanner_jax.data import datatypes
from cplanner_jax.sim import geometry
from cplanner_jax.sim.config import IDMConfig
from cplanner_jax.sim.dynamics import base

_NO_HIT = jnp.inf


def _box_terms(current: datatypes.Trajectory):
  """cos, sin, half length, half width, x, y of each box, `[..., N]`;
  invalid boxes get a hugely negative half length as "other" boxes, so no
  SAT axis overlaps them."""
  half_l = jnp.abs(current.length) / 2
  return base.materialize(
      jnp.cos(current.yaw), jnp.sin(current.yaw), half_l,
      jnp.abs(current.width) / 2, current.x, current.y,
      jnp.where(current.valid, half_l, jnp.float32(-1e9)))


def colliding_shift_interval(current: datatypes.Trajectory):
  """For each agent i and other j, the open interval (lo, hi) of shifts d
  (metres along i's heading) for which i's box moved by d overlaps j's box
  strictly.

  Args:
    current: `[..., N]` boxes at the current frame. Invalid objects j get an
      empty interval; the diagonal (i == j) is not masked here.

  Returns:
    lo, hi: `[..., N(i), N(j)]`; empty where not lo < hi. Degenerate 0 / 0
    cases (a touching edge exactly parallel to the heading) give NaN, which
    compares false, i.e. "separated", as the strict test says.
  """
  c, s, half_l, half_w, x, y, half_l_other = _box_terms(current)
  ci, si, li, wi = (a[..., :, None] for a in (c, s, half_l, half_w))
  cj, sj, lj, wj = (a[..., None, :] for a in (c, s, half_l_other, half_w))
  dx = x[..., None, :] - x[..., :, None]
  dy = y[..., None, :] - y[..., :, None]
  # j's centre and orientation in i's frame (no trig per pair).
  rel_x = ci * dx + si * dy
  rel_y = ci * dy - si * dx
  cos_t = cj * ci + sj * si
  sin_t = sj * ci - cj * si
  abs_c, abs_s = jnp.abs(cos_t), jnp.abs(sin_t)
  # On each SAT axis with unit a, the copy at shift d overlaps iff
  # |a.(c_j - c_i) - d a.heading| < H_a (summed half extents): linear in d.
  # Axis i-forward (rate 1).
  extent = li + abs_c * lj + abs_s * wj
  lo = rel_x - extent
  hi = rel_x + extent
  # j's two axes (rates cos_t and -sin_t): |p - d r| = |sgn(r) p - d |r||.
  for p, sign, rate, extent in (
      (cos_t * rel_x + sin_t * rel_y, jnp.copysign(1.0, cos_t), abs_c,
       abs_c * li + abs_s * wi + lj),
      (cos_t * rel_y - sin_t * rel_x, -jnp.copysign(1.0, sin_t), abs_s,
       abs_s * li + abs_c * wi + wj)):
    inverse_rate = 1.0 / rate  # inf at rate 0: the bounds become +-inf
    q = sign * p
    lo = jnp.maximum(lo, (q - extent) * inverse_rate)
    hi = jnp.minimum(hi, (q + extent) * inverse_rate)
  # Axis i-left (rate 0): overlapping for every shift or for none.
  sideways = jnp.abs(rel_y) < wi + abs_s * lj + abs_c * wj
  return jnp.where(sideways, lo, jnp.inf), hi


def first_colliding_copy(current: datatypes.Trajectory,
                         num_points: int = 10, spacing: float = 1.0):
  """Index of the first of the copies 0..num_points (copy k shifted k *
  spacing ahead) that overlaps object j, per pair.

  Args:
    current: `[..., N]`; invalid objects never collide, an object never
      with itself.

  Returns:
    `[..., N(i), N(j)]` float32: k, or inf where no copy collides.
  """
  lo, hi = colliding_shift_interval(current)
  if spacing != 1.0:
    lo, hi = lo / spacing, hi / spacing
  k = jnp.maximum(jnp.floor(lo) + 1, 0.0)
  num = current.valid.shape[-1]
  valid, = base.materialize(current.valid.astype(jnp.float32))
  pair_ok = (valid[..., :, None] > 0) & ~jnp.eye(num, dtype=bool)
  return jnp.where((k < hi) & (k <= num_points) & pair_ok, k, _NO_HIT)


def find_lead(current: datatypes.Trajectory, config: IDMConfig):
  """Lead distance and speed for every object.

  Returns:
    has_lead `[..., N]` bool, distance `[..., N]` (centre to the first
    colliding copy; 0 becomes `lead_min_distance`), lead speed `[..., N]`
    (the slowest of the objects that overlap that first colliding copy).
  """
  spacing = config.lookahead_distance / config.lookahead_num_points
  k = first_colliding_copy(current, config.lookahead_num_points, spacing)
  k_min = jnp.min(k, axis=-1)
  has_lead = jnp.isfinite(k_min)
  speed = jnp.hypot(current.vel_x, current.vel_y)
  # Several objects can overlap the first colliding copy (a queue seen at an
  # angle); braking for the slowest of them is the safe reading and Waymax's.
  hit_first = (k == k_min[..., None]) & has_lead[..., None]
  lead_speed = jnp.min(jnp.where(hit_first, speed[..., None, :], jnp.inf), -1)
  distance = jnp.where(has_lead, k_min * spacing, 0.0)
  distance = jnp.where(distance == 0, config.lead_min_distance, distance)
  return has_lead, distance, jnp.where(has_lead, lead_speed, 0.0)


def idm_acceleration(speed, has_lead, lead_distance, lead_speed,
                     config: IDMConfig):
  """a (1 - (v / v0)^delta - (s* / s)^2), not clipped; s* = 0 with no lead."""
  cfg = config
  gap = speed * cfg.safe_time_headway + speed * (speed - lead_speed) / (
      2 * jnp.sqrt(cfg.max_accel * cfg.max_decel))
  desired = jnp.where(has_lead, cfg.min_spacing + jnp.maximum(0.0, gap), 0.0)
  safe_distance = jnp.where(has_lead, lead_distance, 1.0)
  return cfg.max_accel * (1 - (speed / cfg.desired_vel)**cfg.exponent -
                          (desired / safe_distance)**2)


def idm_controlled_objects(log_trajectory: datatypes.Trajectory,
                           metadata: datatypes.ObjectMetadata,
                           frame0_exclusion: bool = True,
                           fix_frame0_overlap_quirk: bool = False):
  """Which objects the IDM drives.

  Upstream Waymax's planning environment (`frame0_exclusion`): all non-SDC
  objects except those whose log boxes at frame 0 overlap another's. By
  default invalid frame-0 boxes take part with their (-1, -1, -1 x -1)
  values, sized like Waymax's corner-based test does (|size|), so all of
  them overlap each other and replay the log (the quirk). With the fix,
  pairs are masked by validity at frame 0. The planning harness has no
  exclusion (`frame0_exclusion=False`): every non-SDC object.

  Args:
    log_trajectory: `[..., N, T]`.
    metadata: `[..., N]`.

  Returns:
    `[..., N]` bool.
  """
  not_sdc = ~jnp.asarray(metadata.is_sdc, bool)
  if not frame0_exclusion:
    return not_sdc
  frame0 = log_trajectory.slice_time(0)
  boxes = jnp.stack([frame0.x, frame0.y, jnp.abs(frame0.length),
                     jnp.abs(frame0.width), frame0.yaw], -1)[..., 0, :]
  overlap = geometry.boxes_overlap(boxes[..., :, None, :],
                                   boxes[..., None, :, :])
  num = boxes.shape[-2]
  overlap &= ~jnp.eye(num, dtype=bool)
  if fix_frame0_overlap_quirk:
    valid = frame0.valid[..., 0]
    overlap &= valid[..., :, None] & valid[..., None, :]
  return not_sdc & ~jnp.any(overlap, axis=-1)


@struct.dataclass
class Route:
  """Each object's logged path, prepared once per scenario.

  Attributes:
    x, y: `[..., N, T]` logged positions, +inf where the log is invalid (so
      they are never the nearest waypoint).
    yaw: `[..., N, T]` logged headings.
    last_xy: `[..., N, 2]` the last valid waypoint (inf if none).
  """

  x: Any
  y: Any
  yaw: Any
  last_xy: Any


def make_route(log_trajectory: datatypes.Trajectory) -> Route:
  """The IDM routes of a `[..., N, T]` log."""
  valid = log_trajectory.valid
  x = jnp.where(valid, log_trajectory.x, jnp.inf)
  y = jnp.where(valid, log_trajectory.y, jnp.inf)
  num_t = log_trajectory.num_timesteps
  last = (num_t - 1) - jnp.argmax(valid[..., ::-1], -1)
  take = lambda a: jnp.take_along_axis(a, last[..., None], -1)[..., 0]
  return Route(x=x, y=y, yaw=log_trajectory.yaw,
               last_xy=jnp.stack([take(x), take(y)], -1))


def _nearest_waypoint(route: Route, x, y):
  """Nearest valid waypoint to `[..., N]` points: its x, y, yaw, distance."""
  dist2 = (route.x - x[..., None])**2 + (route.y - y[..., None])**2
  # Plain min reductions and a one-hot sum instead of argmin and gathers,
  # which XLA's CPU backend runs far slower. Ties go to the first frame.
  nearest2 = jnp.min(dist2, -1, keepdims=True)
  frames = jnp.arange(dist2.shape[-1], dtype=jnp.int32)
  first = jnp.min(jnp.where(dist2 == nearest2, frames, dist2.shape[-1]), -1,
                  keepdims=True)
  pick = frames == first
  take = lambda a: jnp.sum(jnp.where(pick, a, 0.0), -1)
  return (take(route.x), take(route.y), take(route.yaw),
          jnp.sqrt(nearest2[..., 0]))


def idm_route_update(current: datatypes.Trajectory,
                     route: Route | datatypes.Trajectory,
                     config: IDMConfig, invalidate_on_end: bool = False
                     ) -> datatypes.Trajectory:
  """Next state of every object under the IDM route policy (`docs/WAYMAX.md`,
  "Route following").

  The object advances (v + v') / 2 dt along its current yaw to a point p.
  The valid logged waypoint w nearest to p decides the end: the object has
  reached the end of its route when w lies within `end_distance` of the last
  valid waypoint, or p lies more than `off_route_distance` from w.

  * Not at the end: p is projected onto the line through w along w's
    heading and takes w's yaw; velocity = v' along the yaw *before* the
    projection.
  * At the end, `invalidate_on_end=False` (Waymax's default): the same
    projection, extrapolated past the last waypoint, with the previous
    velocity unchanged. A parked agent therefore creeps 0.5 a dt^2 = 0.01 m a
    step while its reported velocity stays zero: a Waymax artefact that is
    reproduced on purpose.
  * At the end, `invalidate_on_end=True` (the planning harness): the object
    snaps to w with zero velocity, and is removed only if v' > 1 m/s
    (`end_removal_speed`), so parked and queued agents stay, frozen.

  Args:
    current: `[..., N]` the current simulated states.
    route: from `make_route` (prepare it once per rollout), or the `[..., N,
      T]` log itself.

  Returns:
    `[..., N]` next states (valid: current valid, and not removed).
  """
  if isinstance(route, datatypes.Trajectory):
    route = make_route(route)
  chex.assert_equal_shape([current.x, route.x[..., 0]])
  dt = base.DT
  speed = jnp.hypot(current.vel_x, current.vel_y)
  has_lead, lead_distance, lead_speed = find_lead(current, config)
  accel = idm_acceleration(speed, has_lead, lead_distance, lead_speed, config)
  new_speed = jnp.maximum(0.0, speed + dt * accel)
  advance = (speed + new_speed) / 2 * dt
  heading_x, heading_y = jnp.cos(current.yaw), jnp.sin(current.yaw)
  moved_x, moved_y = base.materialize(current.x + advance * heading_x,
                                      current.y + advance * heading_y)
  way_x, way_y, way_yaw, off_route = _nearest_waypoint(route, moved_x, moved_y)
  way_to_last = jnp.hypot(way_x - route.last_xy[..., 0],
                          way_y - route.last_xy[..., 1])
  ended = ((way_to_last < config.end_distance) |
           (off_route > config.off_route_distance))

  dir_x, dir_y = jnp.cos(way_yaw), jnp.sin(way_yaw)
  along = (moved_x - way_x) * dir_x + (moved_y - way_y) * dir_y
  x = way_x + along * dir_x
  y = way_y + along * dir_y
  vel_x = new_speed * heading_x
  vel_y = new_speed * heading_y
  if invalidate_on_end:
    x = jnp.where(ended, way_x, x)
    y = jnp.where(ended, way_y, y)
    vel_x = jnp.where(ended, 0.0, vel_x)
    vel_y = jnp.where(ended, 0.0, vel_y)
    valid = current.valid & ~(ended & (new_speed > config.end_removal_speed))
  else:
    vel_x = jnp.where(ended, current.vel_x, vel_x)
    vel_y = jnp.where(ended, current.vel_y, vel_y)
    valid = current.valid
  return current.replace(x=x, y=y, yaw=datatypes.wrap_yaw(way_yaw),
                         vel_x=vel_x, vel_y=vel_y, valid=valid)
