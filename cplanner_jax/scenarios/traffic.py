"""The privileged traffic model that produces every generated log.

All agents (the SDC included) move along predetermined route polylines; only
their speed profiles come from the joint 10 Hz rollout:
  * IDM longitudinal control towards a desired speed capped by the route's
    curvature (lateral acceleration <= 2.5 m/s^2, braking 2 m/s^2 ahead);
  * leads: agents occupying the lanes of the route ahead (both lanes while
    changing lane), virtual stopped leads at red/yellow lights, at stop signs
    until the agent has stopped, and at conflict zones when it must yield;
  * conflict zones (`lane_graph`): crossing zones are entered only when no
    one occupies them and no agent with right of way arrives within the
    agent's gap-acceptance time `t_gap`; merges and diverges are ordered by
    progress, and a merging agent accepts a gap the same way;
  * lateral control is exact path following (the route's curvature is
    bounded by construction), so the bicycle inverse recovers the route
    curvature exactly: the speed integrates trapezoidally, i.e.
    ds = (v + v') dt / 2 = v dt + a dt^2 / 2.
Acceleration is clipped to [-6, 3] m/s^2, the kinematic envelope of the logs.

Each behaviour (car following, crossing yields, merge order, lights, stop
signs, brakes and limits) is its own function in `behaviours.py`; this module
holds the routes, the agents, the per-rollout plan and the loop.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cplanner_jax.scenarios import behaviours, polyline

DT = 0.1
MAX_ACCEL = 3.0
MAX_BRAKE = 6.0
LATERAL_ACCEL = 2.5
PREVIEW_BRAKE = 2.0
_BIG = 1e9
# Off-lane points of a route (walkers' run-ups) take this limit (m/s).
DEFAULT_SPEED_LIMIT = 12.0


class Route:
  """A path with lane membership per point.

  Attributes:
    xy, s, heading: `[P, 2]`, `[P]`, `[P]` (heading unwrapped).
    lane1, lane1_s: `[P]` lane id (-1: off-lane) and arc length in it.
    lane2, lane2_s: second lane while changing lanes (-1 otherwise).
  """

  def __init__(self, xy, lane1, lane1_s, lane2=None, lane2_s=None):
    keep = np.concatenate([[True], np.linalg.norm(np.diff(xy, axis=0),
                                                  axis=-1) > 0.05])
    self.xy = np.asarray(xy, np.float64)[keep]
    self.lane1 = np.asarray(lane1, np.int64)[keep]
    self.lane1_s = np.asarray(lane1_s, np.float64)[keep]
    p = len(keep)
    self.lane2 = (np.full(p, -1, np.int64) if lane2 is None else
                  np.asarray(lane2, np.int64))[keep]
    self.lane2_s = (np.zeros(p) if lane2_s is None else
                    np.asarray(lane2_s, np.float64))[keep]
    self.s = polyline.arc_length(self.xy)
    self.heading = polyline.headings(self.xy)
    self.length = float(self.s[-1])

  def lane_ranges(self):
    """lane id -> (offset, lo, hi): lane_s = route_s - offset on [lo, hi]."""
    if getattr(self, '_ranges', None) is None:
      self._ranges = self._lane_ranges()
    return self._ranges

  def _lane_ranges(self):
    out = {}
    for lanes, lane_s in ((self.lane1, self.lane1_s),
                          (self.lane2, self.lane2_s)):
      for lane in np.unique(lanes):
        if lane < 0:
          continue
        idx = np.nonzero(lanes == lane)[0]
        # The offset from points off any lane-change blend, where the route
        # runs along the lane itself: a blend is longer than the lane beside
        # it, and the points before a lane change must map as they did
        # before it was placed (short lane segments hold few other points).
        steady = idx[self.lane2[idx] < 0]
        off = float(np.median((self.s - lane_s)[steady if len(steady)
                                                 else idx]))
        lo, hi = float(self.s[idx[0]]), float(self.s[idx[-1]])
        if lane in out:
          # A lane-change target: its own points (after the blend) set
          # the offset.
          off, l, h = out[lane]
          lo, hi = min(lo, l), max(hi, h)
        out[int(lane)] = (off, lo, hi)
    return out

  def curvature(self):
    return np.diff(self.heading) / np.maximum(np.diff(self.s), 1e-9)

  def speed_limits(self, lanes) -> np.ndarray:
    """`[P]` `speed_limit_profile` on `lanes` (computed once per route)."""
    if getattr(self, '_vlim', None) is None:
      self._vlim = speed_limit_profile(self, lanes, DEFAULT_SPEED_LIMIT)
    return self._vlim

  def at(self, s):
    s = np.clip(s, 0.0, self.length)
    x = np.interp(s, self.s, self.xy[:, 0])
    y = np.interp(s, self.s, self.xy[:, 1])
    return np.stack([x, y], -1), np.interp(s, self.s, self.heading)


def route_from_lanes(lanes, lane_ids, pre=None, post=None) -> Route:
  """Concatenates lanes (ids in order); `pre`/`post` are off-lane polylines."""
  xys, l1, l1s = [], [], []
  if pre is not None:
    xys.append(pre)
    l1.append(np.full(len(pre), -1))
    l1s.append(np.zeros(len(pre)))
  for lane_id in lane_ids:
    lane = lanes[lane_id]
    xys.append(lane.xy)
    l1.append(np.full(len(lane.xy), lane_id))
    l1s.append(lane.s)
  if post is not None:
    xys.append(post)
    l1.append(np.full(len(post), -1))
    l1s.append(np.zeros(len(post)))
  return Route(np.concatenate(xys), np.concatenate(l1), np.concatenate(l1s))


def lane_change_route(route: Route, target: Route, start_s: float,
                      length: float) -> Route:
  """Leaves `route` at `start_s`, blends over `length` m onto `target`.

  `target` must run parallel to `route` (a neighbouring lane sequence).
  The lateral blend is a smoothstep, whose curvature is small for lane
  changes of >= 20 m.
  """
  start_s = float(np.clip(start_s, 0.0, route.length - length - 1.0))
  i0 = int(np.searchsorted(route.s, start_s))
  i1 = int(np.searchsorted(route.s, start_s + length))
  mid = np.arange(i0, i1)
  src = route.xy[mid]
  t_s, _ = polyline.project(src, target.xy, target.s)
  dst = np.stack([np.interp(t_s, target.s, target.xy[:, 0]),
                  np.interp(t_s, target.s, target.xy[:, 1])], -1)
  u = (route.s[mid] - start_s) / length
  b = (u * u * (3 - 2 * u))[:, None]
  blend = (1 - b) * src + b * dst
  # Membership on both lanes during the blend.
  t_lane_id = target.lane1[np.clip(np.searchsorted(target.s, t_s), 0,
                                   len(target.s) - 1)]
  t_lane_s = np.interp(t_s, target.s, target.lane1_s)
  end_s, _ = polyline.project(route.xy[i1:i1 + 1], target.xy, target.s)
  j0 = int(np.searchsorted(target.s, end_s[0] + 0.3))
  xy = np.concatenate([route.xy[:i0], blend, target.xy[j0:]])
  lane1 = np.concatenate([route.lane1[:i0], route.lane1[mid],
                          target.lane1[j0:]])
  lane1_s = np.concatenate([route.lane1_s[:i0], route.lane1_s[mid],
                            target.lane1_s[j0:]])
  lane2 = np.concatenate([route.lane2[:i0], t_lane_id,
                          target.lane2[j0:]])
  lane2_s = np.concatenate([route.lane2_s[:i0], t_lane_s,
                            target.lane2_s[j0:]])
  return Route(xy, lane1, lane1_s, lane2, lane2_s)


def speed_limit_profile(route: Route, lanes, default: float) -> np.ndarray:
  """`[P]` max speed from curvature and lane limits, braking ahead."""
  k = np.abs(route.curvature())
  k = np.concatenate([k, k[-1:]]) if len(k) else np.zeros(1)
  # Drivers do not slow down for their own lane changes (and the profile
  # before a lane change must not depend on whether one follows).
  k = np.where(route.lane2 >= 0, 0.0, k)
  # Smooth curvature over ~3 m so single kinks do not dominate.
  kern = np.ones(7) / 7
  k = np.convolve(np.pad(k, 3, mode='edge'), kern, mode='valid')
  vmax = np.sqrt(LATERAL_ACCEL / np.maximum(k, 1e-6))
  ids = np.unique(route.lane1)
  table = np.array([lanes[l].speed_limit if l >= 0 else default for l in ids])
  limits = table[np.searchsorted(ids, route.lane1)] * 1.15
  vmax = np.minimum(vmax, limits)
  slow = np.nonzero(vmax < vmax.max() - 0.5)[0][::2]
  if len(slow) == 0:
    return vmax
  ds = route.s[slow][None, :] - route.s[:, None]
  reach = np.where(ds >= 0, np.sqrt(vmax[slow][None] ** 2 +
                                    2 * PREVIEW_BRAKE * np.maximum(ds, 0)),
                   np.inf)
  return np.minimum(vmax, reach.min(axis=1))


@dataclasses.dataclass
class Agent:
  """One traffic participant. Kinds: vehicle, cyclist, pedestrian.

  A `route` of None means parked (fixed `xy`, `yaw`). `frozen` agents stay
  where they are on their route (stopped vehicles that others must pass).
  Parameters in `switch` replace the listed fields from `switch['step']` on
  (used so that multimodal decisions only act after the current frame).
  """

  kind: str
  length: float
  width: float
  height: float
  route: Route | None = None
  s0: float = 0.0
  v0: float = 0.0
  v_desired: float = 12.0
  headway: float = 1.5
  accel: float = 1.5
  decel: float = 2.5
  min_gap: float = 2.0
  t_gap: float = 3.0
  # At a stop sign, others who stop within this time (s) after it go
  # first (`behaviours._stop_turns`).
  courtesy: float = 0.0
  xy: np.ndarray | None = None
  yaw: float = 0.0
  frozen: bool = False
  brake: tuple | None = None  # (step, decel, v_target)
  # Comfort: the acceleration rises at most this fast (m/s^3); braking
  # onsets are never delayed.
  max_jerk: float = np.inf
  # A virtual stop line: (arc length on the route, first step, step until
  # which it holds), e.g. waiting behind an obstacle for oncoming traffic.
  hold: tuple | None = None
  # Car following sees this agent from this step on (a stalled car that a
  # driver notices late, and then brakes hard for).
  seen_from: int = 0
  switch: dict | None = None
  # {'step', 'target': Route, 'length'}: a lane change that starts where
  # the agent is at that step; or {'step', 'route'}: a route of the same
  # start, placed in advance, that it takes from that step on.
  lane_change: dict | None = None
  role: str = 'background'


@dataclasses.dataclass
class Rollout:
  s: np.ndarray  # [S, N]
  v: np.ndarray  # [S, N]


def _lane_columns(agents, moving, lanes, num_lanes, lane_index):
  """Per moving agent and lane column: offset, covered range, and whether a
  lane change enters it, `[N, K+1]` each."""
  n = len(moving)
  off = np.full((n, num_lanes + 1), np.nan)
  # Lanes entered by a lane change only count once the change has begun.
  changed_into = np.zeros((n, num_lanes + 1), bool)
  lo = np.full((n, num_lanes + 1), np.nan)
  hi = np.full((n, num_lanes + 1), np.nan)
  for r, i in enumerate(moving):
    route = agents[i].route
    for lid, (o, a, b) in route.lane_ranges().items():
      k = lane_index[lid]
      off[r, k], lo[r, k], hi[r, k] = o, a, b
      first1 = np.nonzero(route.lane1 == lid)[0]
      first2 = np.nonzero(route.lane2 == lid)[0]
      changed_into[r, k] = len(first2) > 0 and (
          not len(first1) or first2[0] < first1[0])
  return off, lo, hi, changed_into


def _conflict_pairs(road_map, ranges) -> behaviours.ConflictPairs:
  """Every pair of agents whose routes cover both lanes of a conflict."""
  lanes = road_map.lanes
  by_lane = {}
  for r, rng in enumerate(ranges):
    for lid in rng:
      by_lane.setdefault(lid, []).append(r)
  fields = [f.name for f in dataclasses.fields(behaviours.ConflictPairs)]
  ent = {k: [] for k in fields}
  for c in road_map.conflicts:
    ai = by_lane.get(c.lane_a)
    aj = by_lane.get(c.lane_b)
    if not ai or not aj:
      continue
    for i in ai:
      oi, loi, hii = ranges[i][c.lane_a]
      zi0, zi1 = oi + c.a_in, oi + c.a_out
      if zi1 < loi - 0.5 or zi0 > hii + 0.5:
        continue
      for j in aj:
        if i == j:
          continue
        oj, loj, hij = ranges[j][c.lane_b]
        zj0, zj1 = oj + c.b_in, oj + c.b_out
        if zj1 < loj - 0.5 or zj0 > hij + 0.5:
          continue
        for key, val in zip(fields, (
            i, j, zi0, zi1, zj0, zj1, c.kind,
            np.sign(lanes[c.lane_b].priority - lanes[c.lane_a].priority))):
          ent[key].append(val)
  return behaviours.ConflictPairs(**{
      k: np.asarray(v, np.float64 if k.startswith('z') else np.int64)
      for k, v in ent.items()})


def _stop_lines(lanes, ranges):
  """(lights, stop signs) along each route."""
  light = {'agent': [], 's': [], 'light': [], 'walk': []}
  sign = {'agent': [], 's': []}
  for r, rng in enumerate(ranges):
    for lid, (o, _, _) in rng.items():
      lane = lanes[lid]
      if lane.light >= 0:
        walk = lane.kind == 'walk'
        light['agent'].append(r)
        light['s'].append(o + (0.0 if walk else lane.length))
        light['light'].append(lane.light)
        light['walk'].append(walk)
      if lane.stop_sign:
        sign['agent'].append(r)
        sign['s'].append(o + lane.length)
  n = len(sign['agent'])
  sign.update(light=np.full(n, -1, np.int64), walk=np.zeros(n, bool))
  return (behaviours.StopLines(**{k: np.asarray(v) for k, v in light.items()}),
          behaviours.StopLines(**{k: np.asarray(v) for k, v in sign.items()}))


def _plan(agents, road_map, moving, num_steps) -> behaviours.RolloutPlan:
  ag = [agents[i] for i in moving]
  lanes = road_map.lanes
  lane_index = {lid: k for k, lid in enumerate(sorted(lanes))}
  num_lanes = len(lane_index)
  # Dense lookup lane id -> column (off-lane -1 and unknown -> num_lanes).
  lookup = np.full(max(lanes) + 2, num_lanes, np.int64)
  for lid, k in lane_index.items():
    lookup[lid] = k
  n = len(moving)
  pmax = max(len(a.route.s) for a in ag)
  gs = np.full((n, pmax), np.inf)
  l1 = np.full((n, pmax), num_lanes, np.int64)
  l1s = np.zeros((n, pmax))
  l2 = np.full((n, pmax), num_lanes, np.int64)
  l2s = np.zeros((n, pmax))
  vlim = np.zeros((n, pmax))
  for r, a in enumerate(ag):
    route = a.route
    p = len(route.s)
    gs[r, :p] = route.s
    l1[r, :p] = lookup[route.lane1]
    l1s[r, :p] = route.lane1_s
    l2[r, :p] = lookup[route.lane2]
    l2s[r, :p] = route.lane2_s
    vlim[r, :p] = route.speed_limits(lanes)
    vlim[r, p:] = vlim[r, p - 1]
  off, lo, hi, changed_into = _lane_columns(agents, moving, lanes, num_lanes,
                                            lane_index)
  ranges = [a.route.lane_ranges() for a in ag]
  lights, stop_signs = _stop_lines(lanes, ranges)
  # Sorted for one binary search over all rows: row r's points offset by
  # r * 1e6, its padding just below row r + 1's (inf padding would break
  # the order, and the search with it).
  flat = (np.where(np.isfinite(gs), gs, behaviours.ROW_STRIDE - 1.0) +
          np.arange(n)[:, None] * behaviours.ROW_STRIDE).ravel()
  return behaviours.RolloutPlan(
      length=np.array([a.length for a in ag]),
      route_length=np.array([a.route.length for a in ag]),
      frozen=np.array([a.frozen for a in ag]),
      pedestrian=np.array([a.kind == 'pedestrian' for a in ag]),
      brake_step=np.array([a.brake[0] if a.brake else _BIG for a in ag]),
      brake_decel=np.array([a.brake[1] if a.brake else 0.0 for a in ag]),
      brake_target=np.array([a.brake[2] if a.brake else 0.0 for a in ag]),
      max_jerk=np.array([a.max_jerk for a in ag], np.float64),
      hold_s=np.array([a.hold[0] if a.hold else np.inf for a in ag]),
      hold_from=np.array([a.hold[1] if a.hold else -1 for a in ag]),
      hold_until=np.array([a.hold[2] if a.hold else -1 for a in ag]),
      seen_from=np.array([a.seen_from for a in ag]),
      lane_offset=off, lane_covered=np.isfinite(off), lane_lo=lo, lane_hi=hi,
      changed_into=changed_into,
      route_s=gs, flat_route_s=flat,
      lane1=l1, lane1_s=l1s, lane2=l2, lane2_s=l2s, speed_limit=vlim,
      num_lanes=num_lanes, conflicts=_conflict_pairs(road_map, ranges),
      lights=lights,
      light_states=(np.stack([l.states for l in road_map.lights])
                    if road_map.lights else
                    np.zeros((0, num_steps), np.int64)),
      stop_signs=stop_signs, time_step=DT)


def _carry_released(old: behaviours.RolloutPlan, released_at: np.ndarray,
                    new: behaviours.RolloutPlan) -> np.ndarray:
  """Stop-sign releases of plan `old` mapped onto plan `new`'s stop lines
  (the same agent and line position; lines new to a route start unreleased)."""
  key = lambda lines: list(zip(lines.agent.tolist(),
                               np.round(lines.s, 3).tolist()))
  known = dict(zip(key(old.stop_signs), released_at.tolist()))
  return np.array([known.get(k, np.inf) for k in key(new.stop_signs)],
                  np.float64)


def simulate(agents, road_map, num_steps: int, trace: int | None = None,
             trace_log: list | None = None,
             behaviours_used=behaviours.BEHAVIOURS,
             route_changes: dict | None = None) -> Rollout:
  """Rolls all agents forward jointly for `num_steps` steps of 0.1 s.

  Returns `s`, `v` `[num_steps, N]` for every agent (parked: 0). With
  `trace` (an index among the moving agents), appends `(step, source, gap,
  accel, other)` of its binding constraint to `trace_log` each step
  (source: the index of the behaviour in `behaviours.BEHAVIOURS`; other:
  the agent or light index, -1 for stop signs). `behaviours_used` replaces
  that tuple (a new behaviour is one more function there).
  `route_changes` {agent index: (step, Route)} gives an agent a new route
  from a step on (a lane change placed where it starts, keeping its arc
  length): before that step everyone moves as without it.
  """
  moving = [i for i, a in enumerate(agents) if a.route is not None]
  agents = list(agents)
  changes_at = {}
  for i, (step, route) in (route_changes or {}).items():
    changes_at.setdefault(step, []).append((i, route))
  ag = [agents[i] for i in moving]
  plan = _plan(agents, road_map, moving, num_steps)
  params = behaviours.Params.of(ag)
  switches = {}
  for r, a in enumerate(ag):
    if a.switch:
      switches.setdefault(a.switch['step'], []).append((r, a.switch))
  s = np.array([a.s0 for a in ag], np.float64)
  v = np.array([a.v0 for a in ag], np.float64)
  released_at = np.full(len(plan.stop_signs.agent), np.inf)
  n = len(moving)
  realised = np.zeros(n)
  s_hist = np.zeros((num_steps, n))
  v_hist = np.zeros((num_steps, n))
  for t in range(num_steps):
    if t in changes_at:
      for i, route in changes_at[t]:
        agents[i] = dataclasses.replace(agents[i], route=route,
                                        lane_change=None)
      new_plan = _plan(agents, road_map, moving, num_steps)
      released_at = _carry_released(plan, released_at, new_plan)
      plan = new_plan
    for r, switch in switches.get(t, ()):
      for key, val in switch.items():
        if key != 'step':
          getattr(params, key)[r] = val
    s_hist[t], v_hist[t] = s, v
    state = behaviours.remember(
        plan, behaviours.step_state(plan, params, t, s, v, released_at))
    released_at = state.released_at
    parts = [b(plan, state) for b in behaviours_used]
    constraints = behaviours.Constraints.concat(parts)
    free = behaviours.free_road(state)
    acc = free.copy()
    if len(constraints.agent):
      lead_acc = behaviours.idm_interaction(state, free, constraints)
      np.minimum.at(acc, constraints.agent, lead_acc)
      if trace is not None and (constraints.agent == trace).any():
        source = np.concatenate([np.full(len(p.agent), k)
                                 for k, p in enumerate(parts)])
        mine = np.nonzero(constraints.agent == trace)[0]
        k = mine[np.argmin(lead_acc[mine])]
        trace_log.append((t, int(source[k]),
                          float(max(constraints.gap[k],
                                    behaviours.MIN_IDM_GAP)),
                          float(lead_acc[k]), int(constraints.other[k])))
    acc = behaviours.apply_brakes_and_limits(plan, state, acc, MAX_ACCEL,
                                             MAX_BRAKE)
    acc = behaviours.limit_jerk(plan, realised, acc, DT)
    v_next = np.maximum(v + acc * DT, 0.0)
    # A car that has come to rest starts from zero acceleration.
    realised = np.where(v_next > 0.0, (v_next - v) / DT, 0.0)
    s = s + (v + v_next) / 2 * DT
    v = v_next
  out_s = np.zeros((num_steps, len(agents)))
  out_v = np.zeros((num_steps, len(agents)))
  out_s[:, moving] = s_hist
  out_v[:, moving] = v_hist
  return Rollout(out_s, out_v)
