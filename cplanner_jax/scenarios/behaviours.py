"""The behaviours of the privileged traffic model, one function each.

`traffic.simulate` rolls every moving agent forward at 10 Hz. At each step
it builds a `StepState` (where every agent is on its route and its lanes),
asks each behaviour in `BEHAVIOURS` for `Constraints` (a lead, real or
virtual, that an agent must keep its IDM gap to), and takes, per agent, the
lowest IDM acceleration over its free-road term and its constraints; then
the scheduled brakes and the kinematic limits apply. A new behaviour is a
new function `(RolloutPlan, StepState) -> Constraints` added to
`BEHAVIOURS`; a behaviour with memory (stop signs) keeps it in `StepState`
and updates it in `remember`.

Arrays over agents are `[N]` (the moving agents, in the order of the scene),
over conflict pairs `[E]`, over stop lines `[L]`; lane columns are `[N, K+1]`
(column K: off-lane or unknown), route points `[N, P]`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cplanner_jax.data import libm
from cplanner_jax.data.datatypes import TrafficLightState
from cplanner_jax.scenarios import lane_graph

# Route arc lengths stay below this (m): the rows of the one flat search
# that finds every agent's route point.
ROW_STRIDE = 1e6
# Leads farther ahead on the route's lanes than this are ignored (m).
LEAD_LOOKAHEAD = 80.0
# A lead counts this far outside the part of its lane the route covers (m).
LANE_RANGE_MARGIN = 1.0
# Arrival times are judged at no less than this speed (m/s).
ETA_MIN_SPEED = 0.3
# Arrivals at a conflict zone this close in time are a tie (s); the lower
# agent index then goes first.
ETA_TIE = 0.2
# Deceleration below which an agent can still stop before a crossing zone,
# i.e. is not yet committed to it (m/s^2).
CONFLICT_STOP_DECEL = 4.5
# A zone is cleared once the rear is this far past its exit (m).
CLEAR_MARGIN = 0.5
# A crosser faster than this (m/s) that cannot stop is committed.
CROSS_COMMIT_SPEED = 0.5
# A committed crosser is yielded to if it arrives within this of i (s).
COMMITTED_ARRIVAL_MARGIN = 1.0
# A yielding agent comes to rest this far before the zone's entry (m).
YIELD_STOP_SHORT = 0.5
# Merge and diverge zones order agents within this distance of the entry
# (m, negative: before it).
MERGE_NEAR = -40.0
# Gap acceptance before a merge looks this far back (m, or this many
# seconds at speed, whichever is farther) and this far ahead.
MERGE_APPROACH = -50.0
MERGE_APPROACH_TIME = 4.0  # s
MERGE_HORIZON = 10.0  # s
# Committed to a merge: unable to stop before it at this deceleration
# (m/s^2), or nearer than this time at speed (s: at freeway speeds a driver
# still slows to merge behind a car long after it could stop), while
# moving faster than `COMMIT_SPEED` (m/s).
MERGE_COMMIT_DECEL = 3.0
MERGE_COMMIT_TIME = 2.0
COMMIT_SPEED = 1.0
# Faster than this (m/s), a merging agent that yields, or drops behind a
# car alongside, aims to stop by the zone's end rather than its entry.
MERGE_TAPER_SPEED = 18.0
# Lights: a vehicle runs a yellow it cannot stop for at this deceleration.
LIGHT_STOP_DECEL = 3.5
# A stop line counts until the front is this far past it (m).
LINE_TOLERANCE = 0.3
# A vehicle comes to rest this far before its stop line (m); a pedestrian
# (whose IDM rest gap is its `min_gap`) this far before its crosswalk.
VEHICLE_LINE_MARGIN = 1.0
KERB_MARGIN = 0.2
# A stop sign releases an agent that has slowed below this speed (m/s)
# within this distance of the line (m), or that has passed it.
STOP_SPEED = 0.3
STOP_REACH = 3.5
# IDM's gap and desired speed are floored at these (m, m/s).
MIN_IDM_GAP = 0.1
MIN_DESIRED_SPEED = 0.1
# A scheduled brake holds until the speed is within this of its target.
BRAKE_TOLERANCE = 0.05
# Slowing down to a lower desired speed (a new limit, a decision) is
# comfortable: IDM's free-road term, 1 - (v / v0)^4, would brake at many
# times `decel`. It is bounded by the agent's comfortable deceleration, and
# by no less than this (m/s^2: the route profile's preview braking).
FREE_ROAD_MIN_BRAKE = 2.0
# Walkers accelerate gently (m/s^2).
PEDESTRIAN_MAX_ACCEL = 1.0


@dataclasses.dataclass
class Params:
  """IDM and gap-acceptance parameters `[N]`; a `switch` overwrites entries
  from its step on (multimodal decisions act after the current frame)."""

  v_desired: np.ndarray
  headway: np.ndarray
  accel: np.ndarray
  decel: np.ndarray
  min_gap: np.ndarray
  t_gap: np.ndarray
  courtesy: np.ndarray

  @classmethod
  def of(cls, agents) -> 'Params':
    return cls(**{f.name: np.array([getattr(a, f.name) for a in agents],
                                   np.float64)
                  for f in dataclasses.fields(cls)})


@dataclasses.dataclass(frozen=True)
class ConflictPairs:
  """Agent pairs `(i, j)` whose routes share a conflict zone `[E]`: the
  zone's entry and exit along each route (m), its kind (`lane_graph`) and
  the sign of j's priority over i."""

  i: np.ndarray
  j: np.ndarray
  zi_in: np.ndarray
  zi_out: np.ndarray
  zj_in: np.ndarray
  zj_out: np.ndarray
  kind: np.ndarray
  prio: np.ndarray


@dataclasses.dataclass(frozen=True)
class StopLines:
  """Stop lines along the routes `[L]`: the agent row, the line's arc
  length on its route, the light (-1: a stop sign) and whether it is a
  crosswalk's (walkers wait before it, not at its end)."""

  agent: np.ndarray
  s: np.ndarray
  light: np.ndarray
  walk: np.ndarray


@dataclasses.dataclass(frozen=True)
class RolloutPlan:
  """Everything fixed during a rollout."""

  length: np.ndarray  # [N]
  route_length: np.ndarray  # [N]
  frozen: np.ndarray  # [N]
  pedestrian: np.ndarray  # [N]
  brake_step: np.ndarray  # [N], scheduled brakes (inf-like when none)
  brake_decel: np.ndarray  # [N]
  brake_target: np.ndarray  # [N]
  max_jerk: np.ndarray  # [N] rise rate of the acceleration (inf: none)
  hold_s: np.ndarray  # [N] a held virtual stop line (inf: none)
  hold_from: np.ndarray  # [N] the steps it holds in: [from, until)
  hold_until: np.ndarray  # [N]
  seen_from: np.ndarray  # [N] the first step car following sees it
  lane_offset: np.ndarray  # [N, K+1]: lane_s = route_s - offset (nan: off)
  lane_covered: np.ndarray  # [N, K+1]: the offset is finite
  lane_lo: np.ndarray  # [N, K+1]: route arc length range on that lane
  lane_hi: np.ndarray  # [N, K+1]
  changed_into: np.ndarray  # [N, K+1]: lane entered by a lane change
  route_s: np.ndarray  # [N, P] (inf past the route's end)
  flat_route_s: np.ndarray  # [N * P] row r's points + r * ROW_STRIDE
  lane1: np.ndarray  # [N, P] lane column of each route point
  lane1_s: np.ndarray  # [N, P]
  lane2: np.ndarray  # [N, P] second lane while changing lanes
  lane2_s: np.ndarray  # [N, P]
  speed_limit: np.ndarray  # [N, P]
  num_lanes: int
  conflicts: ConflictPairs
  lights: StopLines
  light_states: np.ndarray  # [num lights, num steps]
  stop_signs: StopLines
  time_step: float  # s


@dataclasses.dataclass(frozen=True)
class StepState:
  """Where every agent is at step `t`."""

  t: int
  s: np.ndarray  # [N] arc length along the route
  v: np.ndarray  # [N]
  params: Params
  active: np.ndarray  # [N] not yet at its route's end
  lane_a: np.ndarray  # [N] lane column at s (K: off-lane)
  lane_b: np.ndarray  # [N] second lane column while changing lanes
  sa: np.ndarray  # [N] arc length in lane_a
  sb: np.ndarray  # [N] arc length in lane_b
  front: np.ndarray  # [N] arc length of the front bumper
  rear: np.ndarray  # [N]
  desired_speed: np.ndarray  # [N] min(desired, the route's limit at s)
  released_at: np.ndarray  # [L] step its agent stopped at it (inf: not yet)
  arrivals: '_Arrivals | None'  # at the conflict zones (None: no zones)


@dataclasses.dataclass(frozen=True)
class Constraints:
  """Leads `[C]`: agent row, gap to keep (m), lead speed, and the other
  party (agent row, light index, or -1) for tracing."""

  agent: np.ndarray
  gap: np.ndarray
  lead_speed: np.ndarray
  other: np.ndarray

  @classmethod
  def concat(cls, parts) -> 'Constraints':
    parts = [p for p in parts if len(p.agent)]
    if len(parts) < 2:
      return parts[0] if parts else NO_CONSTRAINTS
    return cls(np.concatenate([p.agent for p in parts]),
               np.concatenate([p.gap for p in parts]),
               np.concatenate([p.lead_speed for p in parts]),
               np.concatenate([p.other for p in parts]))

  @classmethod
  def virtual_stops(cls, agent, gap, other) -> 'Constraints':
    """Stopped virtual leads (a line, a zone's entry)."""
    return cls(agent, gap, np.zeros(len(agent)), other)


NO_CONSTRAINTS = Constraints(np.zeros(0, np.int64), np.zeros(0), np.zeros(0),
                             np.zeros(0, np.int64))


def step_state(plan: RolloutPlan, params: Params, t: int, s, v,
               released_at) -> StepState:
  n, num_points = plan.route_s.shape
  rows = np.arange(n)
  # The route point at or before s, found in one search over all rows.
  idx = np.searchsorted(plan.flat_route_s, s + rows * ROW_STRIDE,
                        side='right') - 1
  # Flat indices: one gather per array instead of a 2-D fancy index.
  idx = np.clip(idx - rows * num_points, 0, num_points - 1) + rows * num_points
  at = lambda a: a.ravel()[idx]
  ds = s - at(plan.route_s)
  front, rear = s + plan.length / 2, s - plan.length / 2
  active = s < plan.route_length - 0.1
  return StepState(
      t=t, s=s, v=v, params=params, front=front, rear=rear,
      active=active,
      lane_a=at(plan.lane1), lane_b=at(plan.lane2),
      sa=at(plan.lane1_s) + ds, sb=at(plan.lane2_s) + ds,
      desired_speed=np.minimum(params.v_desired, at(plan.speed_limit)),
      released_at=released_at,
      arrivals=(_arrivals(plan.conflicts, params, front, rear, v, active)
                if len(plan.conflicts.i) else None))


def lane_leads(plan: RolloutPlan, state: StepState) -> Constraints:
  """Car following: the nearest agent ahead on the lanes of the route
  (both lanes while changing lanes)."""
  parts = []
  for lane_j, s_j in ((state.lane_a, state.sa), (state.lane_b, state.sb)):
    cols = np.nonzero((lane_j < plan.num_lanes) & state.active)[0]
    if not len(cols):
      continue
    ii, cc = np.nonzero(plan.lane_covered[:, lane_j[cols]])
    jj = cols[cc]
    lj = lane_j[jj]
    pos = plan.lane_offset[ii, lj] + s_j[jj]
    si = state.s[ii]
    lo_ij = plan.lane_lo[ii, lj]
    # The lane an agent is in counts ahead whatever its plan (a planned
    # lane change must not change who it follows before it starts); lanes
    # entered by a lane change count once it has begun.
    own = state.lane_a[ii] == lj
    started = ~plan.changed_into[ii, lj] | (si >= lo_ij)
    ok = ((((pos >= lo_ij - LANE_RANGE_MARGIN) &
            (pos <= plan.lane_hi[ii, lj] + LANE_RANGE_MARGIN)) | own) &
          started & (pos > si) & (pos - si < LEAD_LOOKAHEAD) & (ii != jj) &
          (plan.seen_from[jj] <= state.t))
    ii, jj = ii[ok], jj[ok]
    gap = pos[ok] - si[ok] - (plan.length[ii] + plan.length[jj]) / 2
    if not len(gap):
      continue
    order = np.lexsort((gap, ii))
    first = order[np.concatenate([[True], ii[order][1:] != ii[order][:-1]])]
    parts.append(Constraints(ii[first], gap[first], state.v[jj[first]],
                             jj[first]))
  return Constraints.concat(parts)


@dataclasses.dataclass(frozen=True)
class _Arrivals:
  """Both parties of every conflict pair, approaching its zone `[E]`."""

  fi: np.ndarray
  fj: np.ndarray
  ri: np.ndarray
  rj: np.ndarray
  vi: np.ndarray
  vj: np.ndarray
  eta_i: np.ndarray
  eta_j: np.ndarray
  live: np.ndarray
  gap_accepted: np.ndarray  # i's gap to j is under i's acceptance time


def _arrivals(c: ConflictPairs, params: Params, front, rear, v,
              active) -> _Arrivals:
  fi, fj, ri, rj, vi, vj = (front[c.i], front[c.j], rear[c.i], rear[c.j],
                            v[c.i], v[c.j])
  eta_i = np.maximum(c.zi_in - fi, 0) / np.maximum(vi, ETA_MIN_SPEED)
  eta_j = np.maximum(c.zj_in - fj, 0) / np.maximum(vj, ETA_MIN_SPEED)
  # i's own arrival is judged accelerating from its speed (a car waiting
  # at the zone reaches it in ~1-2 s, not in distance / crawl speed), so a
  # waiting car still accepts a gap; j's is judged at its speed (a car held
  # at a red light is no threat).
  d_i = np.maximum(c.zi_in - fi, 0)
  a_i = params.accel[c.i]
  eta_i_go = np.minimum(eta_i, (np.sqrt(vi**2 + 2 * a_i * d_i) - vi) / a_i)
  return _Arrivals(
      fi=fi, fj=fj, ri=ri, rj=rj, vi=vi, vj=vj, eta_i=eta_i, eta_j=eta_j,
      live=active[c.i] & active[c.j],
      gap_accepted=(eta_j - eta_i_go) < params.t_gap[c.i])


def crossing_yields(plan: RolloutPlan, state: StepState) -> Constraints:
  """Yielding at crossing zones: i stops before the zone while j occupies
  it, while j has right of way and arrives inside i's gap-acceptance time
  (and i can still stop), or while j is committed and arrives first."""
  c, a = plan.conflicts, state.arrivals
  if a is None:
    return NO_CONSTRAINTS
  tie = c.prio == 0
  in_turn, turn_yield = _stop_turns(plan, state)
  j_prio = (c.prio > 0) | (tie & ((a.eta_j < a.eta_i - ETA_TIE) | (
      (np.abs(a.eta_j - a.eta_i) <= ETA_TIE) & (c.j < c.i))))
  stop_i = (c.zi_in - a.fi) > a.vi**2 / (2 * CONFLICT_STOP_DECEL)
  j_cleared = a.rj > c.zj_out + CLEAR_MARGIN
  i_before = a.fi < c.zi_in
  j_occupies = (a.fj >= c.zj_in) & ~j_cleared
  j_committed = ~j_cleared & (j_occupies | (
      ((c.zj_in - a.fj) <= a.vj**2 / (2 * CONFLICT_STOP_DECEL)) &
      (a.vj > CROSS_COMMIT_SPEED)))
  y = (c.kind == lane_graph.CROSS) & a.live & i_before & ~j_cleared & (
      j_occupies | (~in_turn & j_prio & a.gap_accepted & stop_i) |
      turn_yield |
      (j_committed & (a.eta_j < a.eta_i + COMMITTED_ARRIVAL_MARGIN)))
  return Constraints.virtual_stops(c.i[y], (c.zi_in - YIELD_STOP_SHORT -
                                            a.fi)[y], c.j[y])


def _stop_turns(plan: RolloutPlan, state: StepState):
  """Taking turns at stop signs, per conflict pair `[E]`: (whether both
  parties stop at a sign before the zone with equal priority, as at an
  all-way stop; whether i must let j go first).

  Whoever stopped at its line first goes first (ties: the lower row). An
  agent's turn comes its `courtesy` (s) after its stop: a courteous driver
  waves through whoever stops within that time, and waits for a car still
  approaching that would. The order is total, so no two agents wait for
  each other."""
  c, a = plan.conflicts, state.arrivals
  lines = plan.stop_signs
  if not len(lines.agent):
    none = np.zeros(len(c.i), bool)
    return none, none
  n = len(state.s)
  line_s = np.full(n, np.inf)
  np.minimum.at(line_s, lines.agent, lines.s)
  stopped = np.full(n, np.inf)
  np.minimum.at(stopped, lines.agent, state.released_at * plan.time_step)
  in_turn = ((c.prio == 0) & (line_s[c.i] <= c.zi_in) &
             (line_s[c.j] <= c.zj_in))
  turn_i = stopped[c.i] + state.params.courtesy[c.i]
  turn_j = stopped[c.j] + state.params.courtesy[c.j]
  now = state.t * plan.time_step
  j_first = np.where(np.isfinite(turn_j),
                     (turn_j < turn_i) | ((turn_j == turn_i) & (c.j < c.i)),
                     now + a.eta_j < turn_i)
  return in_turn, in_turn & np.isfinite(turn_i) & j_first


def merge_order(plan: RolloutPlan, state: StepState) -> Constraints:
  """Merge and diverge zones: follow whoever is further along; before a
  merge, a lane without priority accepts a gap as at a crossing."""
  c, a = plan.conflicts, state.arrivals
  if a is None:
    return NO_CONSTRAINTS
  same = c.kind != lane_graph.CROSS
  diverge = c.kind == lane_graph.DIVERGE
  prog_i = a.fi - c.zi_in
  prog_j = a.fj - c.zj_in
  near = (prog_i > MERGE_NEAR) & (prog_j > MERGE_NEAR) & (
      a.rj <= c.zj_out + CLEAR_MARGIN) & (a.ri <= c.zi_out)
  j_ahead = prog_j > prog_i
  # Committed to a merge: in the zone, or moving and unable to stop
  # comfortably before it (an agent waiting at the line is not).
  committed_j = (prog_j > 0) | (
      (prog_j > -a.vj**2 / (2 * MERGE_COMMIT_DECEL)) & (a.vj > COMMIT_SPEED))
  follow = same & a.live & near & j_ahead & (
      diverge | (c.prio == 0) | ~(c.prio < 0) | committed_j)
  committed_i = (prog_i > 0) | (
      (prog_i > -np.minimum(a.vi**2 / (2 * MERGE_COMMIT_DECEL),
                            a.vi * MERGE_COMMIT_TIME)) & (a.vi > COMMIT_SPEED))
  # Gap acceptance before a merge: judged by time, so a car still far back
  # on the main lane counts if it arrives soon after i.
  approaching = (prog_i > np.minimum(MERGE_APPROACH,
                                     -a.vi * MERGE_APPROACH_TIME)) & (
      a.eta_j < MERGE_HORIZON) & (
      a.rj <= c.zj_out + CLEAR_MARGIN) & (a.ri <= c.zi_out)
  y = (same & ~diverge & a.live & approaching & ~j_ahead & (c.prio > 0) &
       ~committed_i & a.gap_accepted)
  # A yielding agent slows to stop by the zone's end, not its entry: it
  # may merge anywhere along the taper, and at speed a stop at the entry
  # would brake hard for a car that will have passed long before.
  y_stop = np.where(a.vi > MERGE_TAPER_SPEED, c.zi_out, c.zi_in)
  # Until i reaches the zone it need only be able to stop at its entry (at
  # speed, its end), so a car alongside is followed gradually, not braked
  # for at once.
  rel_gap = np.maximum(prog_j - prog_i - plan.length[c.j],
                       np.where(a.vi > MERGE_TAPER_SPEED, c.zi_out - a.fi,
                                -prog_i))
  return Constraints.concat([
      Constraints.virtual_stops(c.i[y], (y_stop - YIELD_STOP_SHORT -
                                         a.fi)[y], c.j[y]),
      Constraints(c.i[follow], rel_gap[follow], a.vj[follow], c.j[follow])])


def traffic_lights(plan: RolloutPlan, state: StepState) -> Constraints:
  """Red and yellow lights: a vehicle stops at its line (it runs a yellow
  it cannot stop for); a walker does not step onto a crosswalk."""
  lines = plan.lights
  if not len(lines.agent):
    return NO_CONSTRAINTS
  r = lines.agent
  light = plan.light_states[lines.light, state.t]
  front = state.front[r]
  gap = lines.s - front
  stop_dist = state.v[r]**2 / (2 * LIGHT_STOP_DECEL)
  walk = lines.walk.astype(bool)
  red = light == TrafficLightState.STOP
  yellow = light == TrafficLightState.CAUTION
  must = np.where(walk, (red | yellow) & (front - plan.length[r] < lines.s),
                  (red | (yellow & (gap > stop_dist))) &
                  (gap > -LINE_TOLERANCE))
  must &= gap > -LINE_TOLERANCE
  # A walker comes to rest `KERB_MARGIN` before the kerb-side start of its
  # crosswalk, inside the tolerance band, so a red holds it there.
  margin = np.where(walk, state.params.min_gap[r] - KERB_MARGIN,
                    VEHICLE_LINE_MARGIN)
  return Constraints.virtual_stops(r[must], (gap + margin)[must],
                                   lines.light[must])


def stop_signs(plan: RolloutPlan, state: StepState) -> Constraints:
  """An agent stops at its stop sign's line until `remember` releases it."""
  lines = plan.stop_signs
  if not len(lines.agent):
    return NO_CONSTRAINTS
  hold = ~np.isfinite(state.released_at)
  gap = lines.s - state.front[lines.agent]
  return Constraints.virtual_stops(lines.agent[hold],
                                   gap[hold] + VEHICLE_LINE_MARGIN,
                                   np.full(int(hold.sum()), -1))


def remember(plan: RolloutPlan, state: StepState) -> StepState:
  """Releases the stop signs whose agent has stopped at (or passed) them."""
  lines = plan.stop_signs
  if not len(lines.agent):
    return state
  gap = lines.s - state.front[lines.agent]
  now = (((state.v[lines.agent] < STOP_SPEED) & (gap < STOP_REACH)) |
         (gap < -LINE_TOLERANCE))
  released_at = np.where(np.isfinite(state.released_at), state.released_at,
                         np.where(now, float(state.t), np.inf))
  return dataclasses.replace(state, released_at=released_at)


def holds(plan: RolloutPlan, state: StepState) -> Constraints:
  """A scripted wait: an agent stays behind its hold line until its step
  (a driver waiting behind an obstacle for oncoming traffic to pass)."""
  gap = plan.hold_s - state.front
  held = np.nonzero((state.t >= plan.hold_from) &
                    (state.t < plan.hold_until) & (gap > -LINE_TOLERANCE))[0]
  return Constraints.virtual_stops(held, gap[held] + VEHICLE_LINE_MARGIN,
                                   np.full(len(held), -1))


# Sources of constraints, in the order `simulate`'s trace numbers them.
BEHAVIOURS = (lane_leads, crossing_yields, merge_order, traffic_lights,
              stop_signs, holds)


def free_road(state: StepState) -> np.ndarray:
  """IDM's free-road acceleration `[N]`."""
  p = state.params
  free = p.accel * (1 - libm.power(
      state.v / np.maximum(state.desired_speed, MIN_DESIRED_SPEED), 4))
  return np.maximum(free, -np.maximum(p.decel, FREE_ROAD_MIN_BRAKE))


def idm_interaction(state: StepState, free: np.ndarray,
                    constraints: Constraints) -> np.ndarray:
  """IDM's acceleration `[C]` towards each constraint's lead."""
  p = state.params
  cr = constraints.agent
  cg = np.maximum(constraints.gap, MIN_IDM_GAP)
  cv = constraints.lead_speed
  vc = state.v[cr]
  star = p.min_gap[cr] + np.maximum(
      0.0, vc * p.headway[cr] + vc * (vc - cv) /
      (2 * np.sqrt(p.accel[cr] * p.decel[cr])))
  return free[cr] - p.accel[cr] * (star / cg)**2


def apply_brakes_and_limits(plan: RolloutPlan, state: StepState, acc,
                            max_accel: float, max_brake: float) -> np.ndarray:
  """Scheduled brakes (a lead that brakes hard to a target speed), then the
  kinematic envelope; frozen and finished agents stand still."""
  t, v = state.t, state.v
  braking = (t >= plan.brake_step) & (v > plan.brake_target + BRAKE_TOLERANCE)
  acc = np.where(braking, np.minimum(acc, -plan.brake_decel), acc)
  acc = np.where(t >= plan.brake_step, np.minimum(
      acc, np.where(v > plan.brake_target, acc, 0.0)), acc)
  acc = np.clip(acc, -max_brake,
                np.where(plan.pedestrian, PEDESTRIAN_MAX_ACCEL, max_accel))
  return np.where(plan.frozen | ~state.active, 0.0, acc)


def limit_jerk(plan: RolloutPlan, realised, acc, dt: float) -> np.ndarray:
  """Comfort: the acceleration rises from the last realised one (0 for a
  car at rest, whatever IDM asked) at most `plan.max_jerk`; it may fall at
  once, so a brake for safety is never late."""
  return np.minimum(acc, realised + plan.max_jerk * dt)
