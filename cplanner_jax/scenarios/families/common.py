"""What the family builders share.

The log's timing (`WARMUP_STEPS`, `NUM_STEPS`, `CURRENT_STEP`), the
`Scene` a builder returns, the SDC (`make_sdc`), spawn bookkeeping
(`occupancy`, `register`), a drawn corridor road (`draw_corridor`) with its
background traffic (`corridor_background`), side-street traffic, and the
mode-neutral timing of key actors: `neutral_rollout` runs the scene with
the SDC's decision switched off, and `place_timed_key`,
`time_key_pedestrians` and `clear_conflict_stream` place or clear actors on
it, so that the history stays the same in every mode.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely

from cplanner_jax.data.datatypes import CURRENT_TIME_INDEX, NUM_FRAMES
from cplanner_jax.scenarios import agents as agents_lib
from cplanner_jax.scenarios import (behaviours, lane_graph, maps, polyline,
                                    traffic)


# Simulated warm-up before the first logged frame, so that the history
# already shows settled traffic.
WARMUP_STEPS = 20
NUM_STEPS = WARMUP_STEPS + NUM_FRAMES
CURRENT_STEP = WARMUP_STEPS + CURRENT_TIME_INDEX


# Gap-acceptance times of the two yield/go decisions (s).
T_GAP = {'go': 1.2, 'yield': 6.0, 'ahead': 1.0, 'behind': 5.0}


@dataclasses.dataclass
class Scene:
  """A family builder's scene: the map, every agent (the SDC at `sdc`), and
  the key actors in `interest`. `build` fills in the family, the mode and
  the view radius."""

  road_map: maps.RoadMap
  agents: list
  interest: list
  sdc: int = 0
  family: str = ''
  mode: str = ''
  view_radius: float = 0.0


def lane_seq(segs):
  """The lane ids of a corridor lane's `(i0, i1, lane_id)` segments."""
  return [lane for _, _, lane in segs]


def corridor_route(road_map, segs):
  """The route along a corridor lane's segments, end to end."""
  return traffic.route_from_lanes(road_map.lanes, lane_seq(segs))


# Corridor speed limits (m/s): residential streets or arterials.
RESIDENTIAL_SHARE = 0.4
RESIDENTIAL_SPEED = (7.0, 11.0)
ARTERIAL_SPEED = (11.0, 19.0)
# Freeways: speed limits (m/s) and the on-ramp's taper into the outer lane
# (m), long enough to merge at speed.
FREEWAY_SPEED = (22.0, 30.0)
FREEWAY_TAPER = (110.0, 160.0)


# The share of corridors with bike lanes (both sides), and how many
# cyclists ride each.
BIKE_LANE_SHARE = 0.35
CYCLISTS_PER_BIKE_LANE = (0, 3)
CYCLIST_SPEED = (3.5, 6.5)


def draw_corridor(rng, *, n_fwd_range=(2, 4), merge=False, uturn=False,
                  median=None, curved=None, n_bwd=None, parking=None,
                  lane_width=(3.4, 3.8), speed=None, crosswalk=False,
                  bike=None, freeway=False):
  """`(road_map, speed limit)`: a `corridor_map` with its layout drawn
  from `rng` (lane counts, median, parking, bike lanes, curvature, speed)
  unless the family fixes it. `freeway`: a freeway's speeds and taper, no
  parking, bike lanes or side streets."""
  residential = bool(rng.random() < RESIDENTIAL_SHARE) and not freeway
  drawn = float(rng.uniform(*(FREEWAY_SPEED if freeway else
                              RESIDENTIAL_SPEED if residential else
                              ARTERIAL_SPEED)))
  speed = drawn if speed is None else float(speed)
  curved = bool(rng.random() < 0.5) if curved is None else curved
  n_fwd = int(rng.integers(n_fwd_range[0], n_fwd_range[1] + 1))
  n_bwd = (int(rng.choice(4, p=[0.1, 0.3, 0.4, 0.2])) if n_bwd is None
           else n_bwd)
  median_w = (float(rng.uniform(2.5, 5.0)) if (median if median is not None
                                               else rng.random() < 0.3)
              else 0.0)
  if parking is None:
    parking = (bool(rng.random() < 0.8), bool(rng.random() < 0.7) and n_bwd > 0)
  if bike is None:
    bike = bool(rng.random() < BIKE_LANE_SHARE) and not merge
  if freeway:
    parking, bike = (False, False), False
  road_map = maps.corridor_map(
      rng, length=float(rng.uniform(420.0, 520.0)), curved=curved,
      n_fwd=n_fwd, n_bwd=n_bwd, lane_width=float(rng.uniform(*lane_width)),
      median_width=median_w, uturn=uturn, merge=merge, parking=parking,
      speed_limit=speed,
      crosswalk=float(rng.uniform(0.45, 0.6)) if crosswalk else None,
      bike=(bike, bike), freeway=freeway,
      merge_length=FREEWAY_TAPER if freeway else maps.MERGE_TAPER,
      side_streets=not freeway)
  return road_map, speed


def occupancy(road_map) -> agents_lib.Occupancy:
  """Spawn bookkeeping along each lane of the map's chains (a lane split
  into segments at junctions) as one line."""
  chains = {}
  for lane, chain in road_map.anchors.chains.items():
    offset = 0.0
    for seg in chain:
      if seg == lane:
        chains[lane] = (chain[0], offset)
        break
      offset += road_map.lanes[seg].length
  return agents_lib.Occupancy(chains)


def corridor_background(rng, road_map, agents, occ, speed, density):
  """A corridor's background: traffic on its lanes (`density` per 100 m,
  around `speed`) and arriving at its start, side-street traffic,
  cyclists, parked rows and pedestrians; clears side-street mouths and the
  background turns that would cross the SDC's lanes during the log."""
  corridor = road_map.anchors.corridor
  lanes = [l for segs in corridor.fwd + corridor.bwd for _, _, l in segs]
  outer = [l for _, _, l in corridor.fwd[-1]]
  if corridor.bwd:
    outer += [l for _, _, l in corridor.bwd[-1]]
  # Cyclists keep to the bike lanes where there are some.
  agents_lib.spawn_background(rng, road_map, agents, occ, lanes,
                              density=density, speed=speed,
                              cyclist_lanes=() if road_map.anchors.bike_lanes
                              else outer)
  side_street_traffic(rng, road_map, agents)
  # The corridor's start is in view behind the SDC: traffic keeps coming.
  agents_lib.spawn_entering(rng, road_map, agents,
                            [segs[0][2] for segs in corridor.fwd],
                            density=density, speed=speed,
                            horizon=NUM_STEPS * traffic.DT)
  for lane_id in road_map.anchors.bike_lanes:
    _cyclists(rng, road_map, agents, lane_id)
  ref = corridor.ref
  right, left = road_map.anchors.edge_offsets
  for side, (has, lateral) in enumerate(road_map.anchors.parking):
    if has:
      agents_lib.spawn_parked(rng, agents, ref, lateral,
                              (0.0, polyline.arc_length(ref)[-1]),
                              heading_sign=1.0 if side == 0 else -1.0,
                              fill=float(rng.uniform(0.5, 0.9)))
  # No one walks along a freeway.
  sidewalks = () if road_map.lanes[lanes[0]].freeway else (right - 2.0,
                                                           left + 2.0)
  for offs in sidewalks:
    sidewalk = polyline.offset(ref, offs)
    agents_lib.sidewalk_walkers(rng, agents, sidewalk, int(rng.integers(1, 8)))
    agents_lib.standing_pedestrians(rng, agents, sidewalk,
                                    int(rng.integers(0, 4)))
  clear_mouths(road_map, agents)
  _clear_crossing_turns(road_map, agents)


def _clear_crossing_turns(road_map, agents):
  """Drops the background cars whose turns cross the SDC's lanes during
  the log (left into a side street across them): in the log they wait for
  the SDC, but IDM agents (the protocol) never yield, and would turn into
  it. Crossings once the log is over stay."""
  if not road_map.conflicts:
    maps.finalize(road_map)
  sdc = agents[0]
  routes = [sdc.route] + [sdc.lane_change[k] for k in ('route', 'target')
                          if sdc.lane_change and k in sdc.lane_change]
  lanes = set().union(*(set(r.lane_ranges()) for r in routes))
  clear_conflict_stream(road_map, agents, lanes, NUM_STEPS - CURRENT_STEP,
                        kinds=(lane_graph.CROSS,))


def clear_mouths(road_map, agents):
  """Nothing parks or stands in a side street's or a driveway's mouth."""
  mouths = shapely.union_all([st.mouth for st in
                              road_map.anchors.side_streets])
  agents[:] = [a for a in agents if a.role != 'parked' or
               not shapely.intersects(mouths, shapely.Point(a.xy))]


# Cars queued at a side street's stop sign (0 to 2), and how full its
# parking strips are, from this far past the stop line (m).
SIDE_STREET_QUEUE = (0, 3)
SIDE_STREET_PARKED_FILL = (0.4, 0.9)
SIDE_STREET_PARKED_FROM = 6.0


def side_street_traffic(rng, road_map, agents):
  """Parked rows along side streets with parking, and cars at rest in a
  queue at each side street's stop sign, waiting through the log. Pulling
  out across the main road is the junction families' decision, timed
  there; here it would reach the SDC's history differently per mode, and
  IDM agents (which never yield) would pull out into the SDC."""
  for st in road_map.anchors.side_streets:
    if st.kind != 'street':
      continue
    if st.parking:
      lateral = st.lane_width + maps.SIDE_STREET_PARKING_WIDTH / 2
      fill = float(rng.uniform(*SIDE_STREET_PARKED_FILL))
      reach = (SIDE_STREET_PARKED_FROM,
               polyline.arc_length(st.centre_line)[-1])
      for sign in (1.0, -1.0):
        agents_lib.spawn_parked(rng, agents, st.centre_line, sign * lateral,
                                reach, heading_sign=-sign, fill=fill)
    line = road_map.lanes[st.inbound].length
    front = line + behaviours.VEHICLE_LINE_MARGIN
    for _ in range(int(rng.integers(*SIDE_STREET_QUEUE))):
      route = agents_lib.lane_route(road_map, agents_lib.random_route(
          rng, road_map, st.inbound))
      v_des = road_map.lanes[st.inbound].speed_limit
      car = agents_lib.vehicle(rng, route, 0.0, 0.0, v_des)
      car.s0 = front - car.min_gap - car.length / 2
      if car.s0 - car.length / 2 < 0.0:
        break
      car.hold = (line, 0, NUM_STEPS + 1)
      agents.append(car)
      front = car.s0 - car.length / 2


def _cyclists(rng, road_map, agents, lane_id):
  """Cyclists riding a bike lane, at least 15 m apart."""
  lane = road_map.lanes[lane_id]
  route = agents_lib.lane_route(road_map, [lane_id])
  count = int(rng.integers(*CYCLISTS_PER_BIKE_LANE))
  starts = np.sort(rng.uniform(0.0, lane.length - 40.0, count))
  for s in starts[np.concatenate([[True], np.diff(starts) > 15.0])[:count]
                  if count else []]:
    v = float(rng.uniform(*CYCLIST_SPEED))
    agents.append(agents_lib.vehicle(rng, route, float(s), v, v,
                                     kind='cyclist'))


def register(occ, route, s, agent, back=0.0, front=0.0):
  """Reserves `agent`'s place at arc length `s` on `route` in `occ`, with
  `back` and `front` m kept free of spawned traffic."""
  idx = int(np.searchsorted(route.s, s))
  idx = min(idx, len(route.s) - 1)
  lane = int(route.lane1[idx])
  occ.add(lane, route.lane1_s[idx] + (s - route.s[idx]), agent.length / 2,
          back, front)


# The SDC drives like a comfortable human (WOMD's SDC: peak |accel| ~0.7
# m/s^2, 0.5 s smoothed): gentle IDM acceleration and comfortable
# deceleration, and an acceleration that rises at most this fast (m/s^3).
# Braking for safety is never limited, so lead_brake still brakes hard.
SDC_ACCEL = (0.5, 1.0)
SDC_DECEL = (1.2, 1.8)
SDC_MAX_JERK = (1.0, 2.0)


def make_sdc(rng, route, s0, v0, v_desired, **kw):
  """The SDC: a passenger car on `route` that drives like a comfortable
  human (`SDC_ACCEL`, `SDC_DECEL`, `SDC_MAX_JERK`); `kw` overrides."""
  comfort = dict(accel=float(rng.uniform(*SDC_ACCEL)),
                 decel=float(rng.uniform(*SDC_DECEL)),
                 max_jerk=float(rng.uniform(*SDC_MAX_JERK)))
  agent = agents_lib.vehicle(rng, route, s0, v0, v_desired, kind='vehicle',
                             role='sdc', **{**comfort, **kw})
  # The SDC is a passenger car.
  agent.length = float(rng.uniform(4.6, 5.0))
  agent.width = float(rng.uniform(1.9, 2.05))
  agent.height = float(rng.uniform(1.5, 1.8))
  return agent


def rest_line(agent) -> float:
  """The hold line at which `agent`, at rest at its start, stays exactly
  where it is (IDM rests `min_gap` behind a virtual stop, which sits the
  line margin past the line)."""
  return (agent.s0 + agent.length / 2 + agent.min_gap -
          behaviours.VEHICLE_LINE_MARGIN)


def clear_conflict_stream(road_map, agents, sdc_lanes, horizon_steps,
                          kinds=(lane_graph.CROSS, lane_graph.MERGE)):
  """Removes the background vehicles that would reach a conflict zone (of
  `kinds`: crossing or merge) of the SDC's `sdc_lanes` between 1 s before
  the current frame and `horizon_steps` after it.

  Unbroken streams on the conflicting lanes would hold the SDC's turn past
  the log's end whatever its decision; with them gone, the turn's key
  conflict is the timed key car (`place_timed_key`, placed afterwards).
  Arrivals come from mode-neutral rollouts (SDC switch off), so the history
  stays shared between modes; a second pass catches followers that move up
  into the window once their leaders are gone.

  Returns the mode-neutral rollout of the agents as left (for the next
  timing step to reuse), or None when none was run of them.
  """
  zones = [c for c in road_map.conflicts if c.lane_a in sdc_lanes and
           c.kind in kinds]
  if not zones:
    return None
  t0, t1 = CURRENT_STEP - 10, CURRENT_STEP + horizon_steps
  for _ in range(2):
    first = neutral_rollout(road_map, agents)
    drop = set()
    for i, a in enumerate(agents):
      if (a.role != 'background' or a.route is None or
          a.kind == 'pedestrian'):
        continue
      ranges = a.route.lane_ranges()
      front = first.s[:, i] + a.length / 2
      for c in zones:
        if c.lane_b not in ranges:
          continue
        zone = ranges[c.lane_b][0] + c.b_in
        inside = (front >= zone)[t0:t1 + 1]
        if inside.any() and not (front[t0] >= ranges[c.lane_b][0] + c.b_out
                                 + a.length):
          drop.add(i)
          break
    if not drop:
      return first
    agents[:] = [a for i, a in enumerate(agents) if i not in drop]
  return None


def neutral_rollout(road_map, agents) -> traffic.Rollout:
  """The rollout with the SDC's decision switch off: what both modes share,
  so placements timed on it keep the history mode-independent."""
  sdc = agents[0]
  switch, sdc.switch = sdc.switch, None
  try:
    return traffic.simulate(agents, road_map, NUM_STEPS)
  finally:
    sdc.switch = switch


def time_key_pedestrians(rng, road_map, agents, conn, walk, peds,
                         neutral=None):
  """Lengthens the key pedestrians' sidewalk run-up so that they reach the
  SDC's lane on `walk` 1.5-3.5 s (the first) and ~2 s later (the second)
  after the SDC would reach it: a borderline gap, in which the `go` SDC
  turns first and the `yield` SDC lets them cross, then turns.

  The SDC's arrival comes from a mode-neutral rollout (`neutral`, when it
  is of these agents), so the history stays shared between modes. Returns
  the neutral rollout if it still holds (nothing moved), else None.
  """
  zone = [c for c in road_map.conflicts if c.lane_a == conn and
          c.lane_b == walk]
  deltas = np.cumsum(rng.uniform(1.5, 3.5, len(peds)))
  if not zone:
    return neutral
  sdc = agents[0]
  first = (neutral if neutral is not None else
           neutral_rollout(road_map, agents))
  zone_sdc = sdc.route.lane_ranges()[conn][0] + zone[0].a_in
  reached = np.nonzero(first.s[:, 0] + sdc.length / 2 >= zone_sdc - 1.0)[0]
  if not len(reached):
    return first
  for i, delta in zip(peds, deltas):
    ped = agents[i]
    # Walkers hold about their desired speed (they start at up to it).
    before = (ped.v_desired * (reached[0] * traffic.DT + delta) + ped.s0 -
              zone[0].b_in - ped.length / 2)
    ped.route = agents_lib.walk_route(road_map, walk,
                                      before=float(max(before, 0.5)))
  return None


def place_timed_key(rng, road_map, agents, conflict, key_route, speed,
                    interest, v_factor=(0.8, 1.0), delta=(1.5, 3.5),
                    neutral=None):
  """Adds a key car on `key_route` that reaches `conflict` (SDC lane a, key
  lane b) `delta` s (default 1.5-3.5) after the SDC would: a borderline gap
  (yield or go).

  The SDC's arrival is measured by a first rollout with a mode-neutral SDC
  (no decision switch), so the key's placement, like the rest of the
  history, does not depend on the mode. Background cars around the key's
  start on its lane are removed. `neutral`: that rollout, if already run
  of these agents.
  """
  sdc = agents[0]
  first = (neutral if neutral is not None else
           neutral_rollout(road_map, agents))
  sdc_off = sdc.route.lane_ranges()[conflict.lane_a][0]
  key_off = key_route.lane_ranges()[conflict.lane_b][0]
  zone_sdc = sdc_off + conflict.a_in
  zone_key = key_off + conflict.b_in
  reached = np.nonzero(first.s[:, 0] + sdc.length / 2 >= zone_sdc - 1.0)[0]
  v_key = float(speed * rng.uniform(*v_factor))
  delta = float(rng.uniform(*delta))
  follow_gap = float(rng.uniform(2.5, 5.0))
  if not len(reached):
    return
  key_s = zone_key - v_key * (reached[0] * traffic.DT + delta)
  if key_s < 2.0:
    return
  key = agents_lib.vehicle(rng, key_route, key_s, v_key, v_key, role='key')
  f_s = key_s - v_key * follow_gap - 5.0
  agents[:] = clear_key_lane(agents, key_route, key_s, f_s)
  agents.append(key)
  interest.append(len(agents) - 1)
  if f_s > 2.0:
    agents.append(agents_lib.vehicle(rng, key_route, f_s, v_key, v_key))


def clear_key_lane(agents, key_route, key_s, back_s):
  """The agents less the background ones starting on the key's route
  between `back_s` (less a margin) and a margin ahead of `key_s`."""
  keep = []
  for a in agents:
    if a.route is not None and a.role == 'background':
      i = min(int(np.searchsorted(a.route.s, a.s0)), len(a.route.s) - 1)
      lane = int(a.route.lane1[i])
      # Same lane as the key's start, or the key's next lanes.
      pos = key_route.lane_ranges().get(lane)
      if pos is not None:
        s_on_key = pos[0] + a.route.lane1_s[i]
        if back_s - 12.0 < s_on_key < key_s + 25.0:
          continue
    keep.append(a)
  return keep
