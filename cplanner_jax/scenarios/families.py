"""SDC scenario families: map template + SDC route/behaviour + key actors.

Each family builds a canonical-frame scene from a generator and a `mode`.
The mode is the expert's decision in a multimodal situation (yield or go,
lane change or keep, speed); everything drawn from the generator is drawn in
the same order whatever the mode, and the mode only acts from the current
frame on (`CURRENT_STEP`), so two modes of one seed share their history
exactly and differ only in the future.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely

from cplanner_jax.data.datatypes import (CURRENT_TIME_INDEX, NUM_FRAMES,
                                         TrafficLightState)
from cplanner_jax.scenarios import agents as agents_lib
from cplanner_jax.scenarios import (behaviours, lane_graph, maps, polyline,
                                    traffic)

# Simulated warm-up before the first logged frame, so that the history
# already shows settled traffic.
WARMUP_STEPS = 20
NUM_STEPS = WARMUP_STEPS + NUM_FRAMES
CURRENT_STEP = WARMUP_STEPS + CURRENT_TIME_INDEX

FAMILIES = ('unprotected_left', 'right_turn', 'u_turn', 'lead_brake',
            'cut_in', 'merge', 'pass_stopped', 'cruise', 'stop_sign',
            'parked_street', 'crosswalk', 'freeway_merge')

# The expert's alternative decisions per family.
MODES = {
    'unprotected_left': ('go', 'yield'),
    'right_turn': ('go', 'yield'),
    'u_turn': ('go', 'yield'),
    'lead_brake': ('keep', 'change'),
    'cut_in': ('cut', 'keep'),
    'merge': ('ahead', 'behind'),
    'pass_stopped': ('pass', 'wait'),
    'cruise': ('slow', 'fast'),
    'stop_sign': ('go', 'yield'),
    'parked_street': ('creep', 'wait'),
    'crosswalk': ('go', 'yield'),
    'freeway_merge': ('ahead', 'behind'),
}
# Gap-acceptance times of the two yield/go decisions (s).
_T_GAP = {'go': 1.2, 'yield': 6.0, 'ahead': 1.0, 'behind': 5.0}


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


def _seq(segs):
  return [lane for _, _, lane in segs]


def _corridor_route(road_map, segs):
  return traffic.route_from_lanes(road_map.lanes, _seq(segs))


# Corridor speed limits (m/s): residential streets or arterials.
RESIDENTIAL_SHARE = 0.4
RESIDENTIAL_SPEED = (7.0, 11.0)
ARTERIAL_SPEED = (11.0, 19.0)
# Freeways: speed limits (m/s) and the on-ramp's taper into the outer lane
# (m), long enough to merge at speed.
FREEWAY_SPEED = (22.0, 30.0)
FREEWAY_TAPER = (110.0, 160.0)
# Freeway traffic (vehicles per 100 m of lane): sparser than the city's.
FREEWAY_DENSITY = (2.0, 3.5)
# Merging at speed: the gap acceptance (s) of each decision, and when the
# key car reaches the taper after the SDC would (s). Drivers on a ramp take
# shorter gaps than the city's, and a yielding SDC slots in right behind
# the key car rather than waiting for a long gap in the stream.
FREEWAY_T_GAP = {'ahead': 0.8, 'behind': 2.5}
FREEWAY_KEY_DELAY = (1.2, 2.2)


# The share of corridors with bike lanes (both sides), and how many
# cyclists ride each.
BIKE_LANE_SHARE = 0.35
CYCLISTS_PER_BIKE_LANE = (0, 3)
CYCLIST_SPEED = (3.5, 6.5)


def _corridor_common(rng, *, n_fwd_range=(2, 4), merge=False, uturn=False,
                     median=None, curved=None, n_bwd=None, parking=None,
                     lane_width=(3.4, 3.8), speed=None, crosswalk=False,
                     bike=None, freeway=False):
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


def _occupancy(road_map) -> agents_lib.Occupancy:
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


def _corridor_background(rng, road_map, agents, occ, speed, density):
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
  _side_street_traffic(rng, road_map, agents)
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
  _clear_mouths(road_map, agents)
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
  _clear_conflict_stream(road_map, agents, lanes, NUM_STEPS - CURRENT_STEP,
                         kinds=(lane_graph.CROSS,))


def _clear_mouths(road_map, agents):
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


def _side_street_traffic(rng, road_map, agents):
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


def _lane_s_at(road_map, segs, station):
  """Arc length along a lane sequence at a reference station."""
  total = 0.0
  for i0, i1, lane in segs:
    if station <= i1:
      return total + road_map.lanes[lane].s[max(station - i0, 0)]
    total += road_map.lanes[lane].length
  return total


def _register(occ, route, s, agent, back=0.0, front=0.0):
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


def _sdc(rng, route, s0, v0, v_desired, **kw):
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


# ----------------------------------------------------------------------------
# Corridor families.


def _corridor_sdc_setup(rng, road_map, speed, lane_index):
  corridor = road_map.anchors.corridor
  segs = corridor.fwd[lane_index]
  route = _corridor_route(road_map, segs)
  s0 = float(rng.uniform(35.0, 60.0))
  v0 = float(speed * rng.uniform(0.75, 1.0))
  return route, s0, v0


# Cruise: the share of SDCs that start stopped in a queue (held by a light
# or congestion beyond the map; real SDCs are at rest at frame 10 in about
# 1 of 5 logs), the step at which the queue's head moves off, and each
# follower's start delay after the car ahead (steps). In the `slow` mode
# the SDC sets off this much later (a hesitant start).
CRUISE_QUEUED = 0.5
QUEUE_RELEASE = (CURRENT_STEP - 20, CURRENT_STEP - 5)
QUEUE_REACTION = (4, 8)
QUEUE_AHEAD = (1, 4)
QUEUE_HESITATION = 40
# Drivers pull away from a standstill more briskly than they speed up in
# flow (m/s^2, the SDC's IDM acceleration when queued).
QUEUE_START_ACCEL = (1.0, 1.6)


def _rest_line(agent) -> float:
  """The hold line at which `agent`, at rest at its start, stays exactly
  where it is (IDM rests `min_gap` behind a virtual stop, which sits the
  line margin past the line)."""
  return (agent.s0 + agent.length / 2 + agent.min_gap -
          behaviours.VEHICLE_LINE_MARGIN)


def _queue_ahead(rng, route, sdc, speed, agents, occ, hesitation):
  """Stopped cars ahead of the SDC on its route, each at its rest gap
  behind the next; the head moves off at a drawn step, each follower (the
  SDC last, `hesitation` steps later still) a reaction later. Holds keep
  every car at rest until then."""
  release = int(rng.integers(*QUEUE_RELEASE))
  queue = []
  s_back, back_length, back_gap = sdc.s0, sdc.length, sdc.min_gap
  for _ in range(int(rng.integers(*QUEUE_AHEAD))):
    car = agents_lib.vehicle(rng, route, 0.0, 0.0,
                             speed * float(rng.uniform(0.8, 1.0)))
    car.s0 = s_back + back_length / 2 + back_gap + car.length / 2
    queue.append(car)
    s_back, back_length, back_gap = car.s0, car.length, car.min_gap
  for car in queue:
    _register(occ, route, car.s0, car, back=0.0, front=0.0)
  _register(occ, route, queue[-1].s0, queue[-1], back=0.0, front=30.0)
  # The head first; the SDC starts after the current frame, so every log's
  # SDC is at rest at frame 10.
  followers = queue[::-1] + [sdc]
  for car in followers:
    car.hold = (_rest_line(car), 0, release)
    release += int(rng.integers(*QUEUE_REACTION))
  sdc.hold = (sdc.hold[0], 0, max(sdc.hold[2], CURRENT_STEP + 1) +
              hesitation)
  agents.extend(queue)


def cruise(rng, mode):
  road_map, speed = _corridor_common(rng)
  agents, occ = [], _occupancy(road_map)
  corridor = road_map.anchors.corridor
  lane = int(rng.integers(len(corridor.fwd)))
  route, s0, v0 = _corridor_sdc_setup(rng, road_map, speed, lane)
  queued = bool(rng.random() < CRUISE_QUEUED)
  factor = float(rng.uniform(0.55, 0.7)) if mode == 'slow' else float(
      rng.uniform(1.0, 1.15))
  sdc = _sdc(rng, route, s0, 0.0 if queued else v0, speed,
             switch={'step': CURRENT_STEP, 'v_desired': speed * factor})
  agents.append(sdc)
  if queued:
    sdc.accel = float(rng.uniform(*QUEUE_START_ACCEL))
    _register(occ, route, s0, sdc, back=12.0, front=0.0)
    _queue_ahead(rng, route, sdc, speed, agents, occ,
                 QUEUE_HESITATION if mode == 'slow' else 0)
  else:
    _register(occ, route, s0, sdc, back=12.0, front=30.0 + speed * 3)
  _corridor_background(rng, road_map, agents, occ, speed,
                       density=float(rng.uniform(4.0, 9.0)))
  return Scene(road_map, agents, [])


def _multi_lane_start(rng):
  """The opening the 2-3 lane corridor families share.

  Returns the map, its speed limit, the SDC's route, the route of a lane
  beside it, and the SDC's start (arc length, speed) on its route. The draws
  from `rng` come in one fixed order, so each family's scene is unchanged.
  """
  road_map, speed = _corridor_common(rng, n_fwd_range=(2, 3))
  lanes = road_map.anchors.corridor.fwd
  lane = int(rng.integers(len(lanes)))
  other = lane + 1 if lane + 1 < len(lanes) else lane - 1
  route, s0, v0 = _corridor_sdc_setup(rng, road_map, speed, lane)
  return road_map, speed, route, _corridor_route(road_map, lanes[other]), s0, v0


def _keep_beside_clear(occ, route, s0, neighbour, *, back, front):
  """Reserves `neighbour` beside the SDC's start (`s0` on `route`) so that
  background traffic leaves room for a lane change into it."""
  ts, _ = polyline.project(route.at(s0)[0][None], neighbour.xy, neighbour.s)
  i = int(np.searchsorted(neighbour.s, ts[0]))
  occ.add(int(neighbour.lane1[i]), float(neighbour.lane1_s[i]), 3.0, back,
          front)


# A lead that brakes to a halt does so for a stalled car in the lane ahead
# (m between them at rest); IDM agents (the protocol) brake for
# it too, where a scripted brake alone would vanish. The lead rests at least
# IDM's 2 m rest gap behind it, so an IDM lead never stops short of the
# log's.
LEAD_BLOCKER_GAP = (2.5, 4.0)
LEAD_REST_GAP = (2.0, 3.0)


def _block_lead(rng, road_map, agents, occ, route):
  """Puts a stopped car where the braking lead (`agents[1]`) comes to rest
  in the mode-neutral rollout."""
  lead = agents[1]
  lead.min_gap = float(rng.uniform(*LEAD_REST_GAP))
  out = _neutral_rollout(road_map, agents)
  stopped = np.nonzero((np.arange(NUM_STEPS) > lead.brake[0]) &
                       (out.v[:, 1] < 0.05))[0]
  rest = int(stopped[0]) if len(stopped) else NUM_STEPS - 1
  rest_s = float(out.s[rest, 1])
  # Car following sees it once the lead is at rest (IDM's own braking for
  # it would stop the lead short of where its hard brake does).
  blocker = agents_lib.vehicle(rng, route, 0.0, 0.0, 0.0, role='stopped',
                               frozen=True, seen_from=rest)
  blocker.s0 = (rest_s + lead.length / 2 +
                max(float(rng.uniform(*LEAD_BLOCKER_GAP)), lead.min_gap) +
                blocker.length / 2)
  agents.append(blocker)
  # Nothing between the lead and the stalled car (background would slow the
  # lead, which then stops short of where the rollout above put it).
  _register(occ, route, lead.s0, lead, back=0.0,
            front=blocker.s0 - lead.s0 + 10.0)


def lead_brake(rng, mode):
  road_map, speed, route, neighbour, s0, v0 = _multi_lane_start(rng)
  agents, occ = [], _occupancy(road_map)
  v0 = speed * 0.9
  sdc = _sdc(rng, route, s0, v0, speed, headway=float(rng.uniform(1.2, 1.6)))
  agents.append(sdc)
  gap = float(v0 * rng.uniform(1.3, 2.0) + 4.0)
  lead_s = s0 + gap + 5.0
  brake_step = CURRENT_STEP + int(rng.integers(3, 20))
  lead = agents_lib.vehicle(rng, route, lead_s, v0, speed, role='lead')
  lead.length = float(min(lead.length, 5.2))
  lead.brake = (brake_step, float(rng.uniform(4.0, 6.0)),
                float(rng.choice([0.0, 0.3 * v0])))
  agents.append(lead)
  _register(occ, route, s0, sdc, back=12.0, front=0.0)
  _register(occ, route, lead_s, lead, back=0.0, front=25.0)
  if lead.brake[2] == 0.0:
    _block_lead(rng, road_map, agents, occ, route)
  # The neighbouring lane is kept clear near the SDC (whatever the mode) so
  # that the lane change is possible.
  _keep_beside_clear(occ, route, s0, neighbour, back=35.0, front=70.0)
  if mode == 'change':
    sdc.lane_change = {'step': brake_step + 4, 'target': neighbour,
                       'length': max(22.0, 2.2 * v0)}
  _corridor_background(rng, road_map, agents, occ, speed,
                       density=float(rng.uniform(4.0, 8.0)))
  return Scene(road_map, agents, [1])


def cut_in(rng, mode):
  road_map, speed, route, neighbour, s0, v0 = _multi_lane_start(rng)
  agents, occ = [], _occupancy(road_map)
  sdc = _sdc(rng, route, s0, v0, speed)
  agents.append(sdc)
  ts, _ = polyline.project(route.at(s0)[0][None], neighbour.xy,
                           neighbour.s)
  ahead = float(rng.uniform(6.0, 14.0))
  cut_s = float(ts[0]) + ahead
  cutter = agents_lib.vehicle(rng, neighbour, cut_s, v0 * 0.95,
                              speed * float(rng.uniform(0.8, 0.95)),
                              role='cut_in')
  cutter.length = float(min(cutter.length, 5.2))
  agents.append(cutter)
  _register(occ, route, s0, sdc, back=12.0, front=45.0)
  _register(occ, neighbour, cut_s, cutter, back=25.0, front=15.0)
  # Drawn in both modes so that the rest of the scene is the same.
  cut_step = CURRENT_STEP + int(rng.integers(2, 15))
  cut_length = float(rng.uniform(14.0, 22.0))
  if mode == 'cut':
    cutter.lane_change = {'step': cut_step, 'target': route,
                          'length': cut_length}
  _corridor_background(rng, road_map, agents, occ, speed,
                       density=float(rng.uniform(4.0, 8.0)))
  return Scene(road_map, agents, [1])


def pass_stopped(rng, mode):
  road_map, speed, route, neighbour, s0, v0 = _multi_lane_start(rng)
  agents, occ = [], _occupancy(road_map)
  v0 = min(v0, 12.0)
  sdc = _sdc(rng, route, s0, v0, min(speed, 12.0))
  agents.append(sdc)
  stop_s = s0 + v0 * 3.0 + float(rng.uniform(45.0, 70.0))
  stopped = agents_lib.vehicle(rng, route, stop_s, 0.0, 0.0, role='stopped',
                               frozen=True)
  agents.append(stopped)
  _register(occ, route, s0, sdc, back=12.0, front=0.0)
  _register(occ, route, stop_s, stopped, back=0.0, front=20.0)
  _keep_beside_clear(occ, route, s0, neighbour, back=30.0,
                     front=stop_s - s0 + 60.0)
  if mode == 'pass':
    lc_len = max(20.0, 2.2 * v0)
    # The pass begins after the current frame (the history is shared).
    start = max(stop_s - 8.0 - lc_len, s0 + 3.3 * v0 + 3.0)
    # Taken after the current frame: before it, the conflicts ahead on the
    # lane it would have kept are the same in both modes.
    sdc.lane_change = {'step': CURRENT_STEP, 'route': traffic.lane_change_route(
        route, neighbour, start, lc_len)}
    # Passing needs the lane beside the stopped car: keep it free ahead.
  _corridor_background(rng, road_map, agents, occ, speed,
                       density=float(rng.uniform(4.0, 8.0)))
  return Scene(road_map, agents, [1])


def merge(rng, mode, freeway=False):
  """The SDC's lane ends in a taper: it merges `ahead` of the key car in
  the lane beside, or `behind` it."""
  if freeway:
    road_map, speed = _corridor_common(
        rng, n_fwd_range=(2, 3), merge=True, curved=False, median=True,
        n_bwd=int(rng.integers(2, 4)), lane_width=(3.6, 3.8), freeway=True)
  else:
    road_map, speed = _corridor_common(rng, n_fwd_range=(1, 2), merge=True,
                                       curved=False)
  agents, occ = [], _occupancy(road_map)
  drop = road_map.anchors.lane_drop
  corridor = road_map.anchors.corridor
  target_segs = corridor.fwd[-2]
  route = traffic.route_from_lanes(road_map.lanes, [drop.drop_lane,
                                                    drop.target_lane])
  merge_s = road_map.lanes[drop.drop_lane].s[drop.start]
  v0 = float(speed * rng.uniform(0.7, 0.9))
  # At the current frame the SDC is still 2-5 s from the taper (on a
  # freeway 1.5-3.5 s, the taper being longer), free to merge ahead of or
  # behind the key car.
  s0 = merge_s - v0 * float(rng.uniform(*((4.5, 6.5) if freeway else
                                          (5.5, 8.0))))
  t_gap = (FREEWAY_T_GAP if freeway else _T_GAP)[mode]
  sdc = _sdc(rng, route, max(s0, 10.0), v0, speed,
             switch={'step': CURRENT_STEP, 't_gap': t_gap},
             t_gap=FREEWAY_T_GAP['behind'] if freeway else 3.0)
  agents.append(sdc)
  _register(occ, route, sdc.s0, sdc, back=10.0, front=20.0)
  main_route = _corridor_route(road_map, target_segs)
  _corridor_background(rng, road_map, agents, occ, speed,
                       density=float(rng.uniform(*(
                           FREEWAY_DENSITY if freeway else (2.5, 5.0)))))
  if freeway:
    # The SDC leads on the ramp: a ramp car ahead that found no gap at
    # speed would stand at the taper's end, and hold the SDC there too.
    agents[:] = [a for a in agents if a.role != 'background' or
                 a.route is None or a.route.lane1[0] != drop.drop_lane or
                 a.s0 < sdc.s0]
  maps.finalize(road_map)
  interest = []
  upstream = [seg for seg in target_segs if seg[1] == drop.end][0][2]
  conflict = [c for c in road_map.conflicts if c.lane_a == drop.drop_lane
              and c.lane_b == upstream]
  if conflict:
    _place_timed_key(rng, road_map, agents, conflict[0], main_route, speed,
                     interest, v_factor=(0.75, 0.95),
                     delta=FREEWAY_KEY_DELAY if freeway else (1.5, 3.5))
  return Scene(road_map, agents, interest)


def freeway_merge(rng, mode):
  """An on-ramp joining a divided freeway at 22-30 m/s: `merge` at
  speed, freeway lanes (WOMD type 1), no parking or pedestrians."""
  return merge(rng, mode, freeway=True)


def u_turn(rng, mode):
  road_map, speed = _corridor_common(rng, n_fwd_range=(1, 2), uturn=True,
                                     median=True, n_bwd=2, curved=False)
  agents, occ = [], _occupancy(road_map)
  opening = road_map.anchors.uturn
  corridor = road_map.anchors.corridor
  lanes = road_map.lanes
  before_lanes = _seq(corridor.fwd[0])
  before = before_lanes[:before_lanes.index(opening.from_lane) + 1]
  after_lanes = _seq(corridor.bwd[-1])
  after = after_lanes[after_lanes.index(opening.to_lane):]
  route = traffic.route_from_lanes(lanes, before + [opening.lane] + after)
  u_s = sum(lanes[l].length for l in before)
  v0 = float(rng.uniform(6.0, 10.0))
  # At the current frame (3 s in) the SDC is ~1-3 s from the opening, so
  # that the slow U-turn itself (~5 s) fits in the log.
  s0 = u_s - v0 * 3.0 - float(rng.uniform(3.0, 12.0))
  sdc = _sdc(rng, route, s0, v0, min(speed, 12.0),
             switch={'step': CURRENT_STEP, 't_gap': _T_GAP[mode]}, t_gap=3.0)
  agents.append(sdc)
  _register(occ, route, s0, sdc, back=10.0, front=u_s - s0)
  _corridor_background(rng, road_map, agents, occ, speed,
                       density=float(rng.uniform(2.0, 4.0)))
  maps.finalize(road_map)
  neutral = _clear_conflict_stream(road_map, agents, [opening.lane],
                                   NUM_STEPS - CURRENT_STEP)
  inner_b = _corridor_route(road_map, corridor.bwd[0])
  inner_lanes = set(_seq(corridor.bwd[0]))
  conflict = [c for c in road_map.conflicts if c.lane_a == opening.lane and
              c.lane_b in inner_lanes]
  interest = []
  if conflict:
    # The U-turn crawls through the zone (~3 m/s): the borderline gap is
    # later than at a junction.
    _place_timed_key(rng, road_map, agents, conflict[0], inner_b, speed,
                     interest, v_factor=(0.7, 0.9), delta=(3.0, 5.0),
                     neutral=neutral)
  return Scene(road_map, agents, interest)


def crosswalk(rng, mode):
  """A mid-block zebra crossing: pedestrians step onto it just after the
  SDC would reach it; `go` passes first, `yield` stops and lets them
  cross."""
  road_map, speed = _corridor_common(rng, n_fwd_range=(1, 2), median=False,
                                     crosswalk=True)
  maps.finalize(road_map)
  agents, occ = [], _occupancy(road_map)
  corridor = road_map.anchors.corridor
  zebra = road_map.anchors.crosswalk
  lane_index = int(rng.integers(len(corridor.fwd)))
  segs = corridor.fwd[lane_index]
  route = _corridor_route(road_map, segs)
  station_s = _lane_s_at(road_map, segs, zebra.station)
  v0 = float(speed * rng.uniform(0.75, 1.0))
  # The SDC reaches the crossing 3-5 s after the current frame: a yield
  # brakes at ~1.5 m/s^2, not hard.
  s0 = max(station_s - v0 * (3.0 + float(rng.uniform(3.0, 5.0))), 10.0)
  # Until its decision the SDC does not slow for walkers still on the kerb
  # (a short gap acceptance), so the key walkers' timing holds.
  sdc = _sdc(rng, route, s0, v0, speed,
             switch={'step': CURRENT_STEP, 't_gap': _T_GAP[mode]}, t_gap=0.5)
  agents.append(sdc)
  # Nothing ahead of the SDC in its lane hides the decision.
  _register(occ, route, s0, sdc, back=12.0, front=station_s - s0 + 30.0)
  walk = zebra.walk[0]
  peds = [agents_lib.pedestrian(rng, agents_lib.walk_route(
      road_map, walk, before=float(rng.uniform(0.5, 2.0))),
                                float(rng.uniform(0.0, 1.0)))
          for _ in range(int(rng.integers(1, 3)))]
  agents.extend(peds)
  _corridor_background(rng, road_map, agents, occ, speed,
                       density=float(rng.uniform(3.0, 7.0)))
  # No car parks on the crossing or just before it.
  centre = corridor.ref[zebra.station]
  agents[:] = [a for a in agents if a.role != 'parked' or a.kind ==
               'pedestrian' or np.linalg.norm(a.xy - centre) > 9.0]
  interest = [i for i, a in enumerate(agents) if any(a is p for p in peds)]
  conn = int(route.lane1[np.searchsorted(route.s, station_s)])
  # The SDC's arrival is timed without the key walkers (left on their
  # short run-ups they would hold it at the crossing).
  unhindered = _neutral_rollout(road_map, [a for i, a in enumerate(agents)
                                           if i not in interest])
  _time_key_pedestrians(rng, road_map, agents, conn, walk, interest,
                        unhindered)
  return Scene(road_map, agents, interest)


# A parked-car street: the double-parked van's protrusion into the SDC's
# lane (m) and the SDC's clearance as it squeezes past (m).
VAN_PROTRUSION = (0.7, 1.1)
SQUEEZE_CLEARANCE = (0.35, 0.5)
# The nudge around the van ramps over this length (m) each side.
NUDGE_RAMP = 15.0


def _nudged(route: traffic.Route, s_from: float, s_to: float,
            offset: float) -> traffic.Route:
  """`route` shifted `offset` m to its left over [s_from, s_to], with
  smoothstep ramps of `NUDGE_RAMP` either side; lane membership is kept
  (the SDC stays in its lane, the nudge only leans past an obstacle)."""
  up = maps.smoothstep((route.s - (s_from - NUDGE_RAMP)) / NUDGE_RAMP)
  down = maps.smoothstep(((s_to + NUDGE_RAMP) - route.s) / NUDGE_RAMP)
  lateral = offset * np.minimum(up, down)
  normal = np.stack([-np.sin(route.heading), np.cos(route.heading)], -1)
  return traffic.Route(route.xy + lateral[:, None] * normal, route.lane1,
                       route.lane1_s, route.lane2, route.lane2_s)


def parked_street(rng, mode):
  """A narrow two-way street lined with parked cars: a double-parked van
  juts into the SDC's lane, an oncoming car arrives as the SDC reaches it.
  `creep` squeezes past slowly beside the oncoming car, `wait` stops behind
  the van until it has passed."""
  road_map, speed = _corridor_common(
      rng, n_fwd_range=(1, 1), n_bwd=1, median=False, parking=(True, True),
      lane_width=(3.3, 3.6), speed=float(rng.uniform(7.0, 10.0)), bike=False)
  agents, occ = [], _occupancy(road_map)
  corridor = road_map.anchors.corridor
  w = corridor.lane_width
  route = _corridor_route(road_map, corridor.fwd[0])
  v0 = float(speed * rng.uniform(0.7, 1.0))
  s0 = float(rng.uniform(35.0, 60.0))
  # The SDC reaches the van 4-6 s after the current frame, so that a wait
  # before the nudge brakes gently.
  van_length = float(rng.uniform(5.5, 6.8))
  van_width = float(rng.uniform(2.0, 2.2))
  van_s = s0 + v0 * (3.0 + float(rng.uniform(4.0, 6.0))) + van_length / 2
  sdc = _sdc(rng, route, s0, v0, speed)
  protrusion = float(rng.uniform(*VAN_PROTRUSION))
  nudge = max(protrusion - (w - sdc.width) / 2 +
              float(rng.uniform(*SQUEEZE_CLEARANCE)), 0.0)
  van_from, van_to = van_s - van_length / 2 - 2.0, van_s + van_length / 2 + 1.0
  sdc.route = _nudged(route, van_from, van_to, nudge)
  agents.append(sdc)
  _register(occ, route, s0, sdc, back=12.0, front=van_s - s0 + 20.0)
  xy, head = route.at(van_s)
  normal = np.array([-np.sin(head), np.cos(head)])
  lateral = -(w / 2) + protrusion - van_width / 2
  van = traffic.Agent(kind='vehicle', length=van_length, width=van_width,
                      height=float(rng.uniform(2.3, 2.8)),
                      xy=xy + lateral * normal, yaw=float(head),
                      role='double_parked')
  oncoming = _corridor_route(road_map, corridor.bwd[0])
  _corridor_background(rng, road_map, agents, occ, speed,
                       density=float(rng.uniform(2.0, 5.0)))
  # The parked row gives way to the van.
  agents[:] = [a for a in agents if a.role != 'parked' or a.kind ==
               'pedestrian' or np.linalg.norm(a.xy - van.xy) > van_length]
  agents.append(van)
  key = None
  # The oncoming lane is clear around the squeeze but for the key car,
  # which reaches the van within 1.5 s of the SDC (mode-neutral timing).
  first = _neutral_rollout(road_map, agents)
  reached = np.nonzero(first.s[:, 0] + sdc.length / 2 >= van_from)[0]
  if not len(reached):
    return Scene(road_map, agents, [len(agents) - 1])
  t_sdc = reached[0] * traffic.DT
  ts, _ = polyline.project(xy[None], oncoming.xy, oncoming.s)
  van_on = float(ts[0])
  # A creeping pass takes up to ~15 s: the window covers it.
  window = slice(max(reached[0] - 40, 0), reached[0] + 200)
  oncoming_lanes = set(oncoming.lane_ranges())
  keep = []
  for i, a in enumerate(agents):
    if (a.role == 'background' and a.route is not None and
        a.kind != 'pedestrian' and
        oncoming_lanes & set(a.route.lane_ranges())):
      pos, _ = polyline.project(a.route.at(first.s[window, i])[0],
                                oncoming.xy, oncoming.s)
      if (np.abs(pos - van_on) < 30.0).any():
        continue
    keep.append(a)
  agents[:] = keep
  v_key = float(speed * rng.uniform(0.8, 1.0))
  delta = float(rng.uniform(-0.5, 1.5))
  key_s = van_on - v_key * (t_sdc + delta)
  if key_s > 2.0:
    key = agents_lib.vehicle(rng, oncoming, key_s, v_key, v_key, role='key')
    # A passenger car: the squeeze leaves room for one, not for a truck.
    key.length = float(min(key.length, 5.2))
    key.width = float(min(key.width, 2.0))
    agents.append(key)
    if mode == 'wait':
      # Waits before the nudge until the key car's rear is past the van,
      # and 2 s more.
      passed = (van_on + van_length / 2 - key_s + key.length / 2) / v_key
      sdc.hold = (van_from - NUDGE_RAMP, CURRENT_STEP,
                  int(round((passed + 2.0) / traffic.DT)))
  if mode == 'creep':
    sdc.switch = {'step': CURRENT_STEP,
                  'v_desired': float(rng.uniform(2.5, 4.0))}
  interest = [i for i, a in enumerate(agents) if a is van or a is key]
  return Scene(road_map, agents, interest)


# ----------------------------------------------------------------------------
# Intersection families.


def _intersection_background(rng, road_map, agents, occ, speed, density,
                             quiet_walks=()):
  """Traffic, parked cars and pedestrians; no pedestrians start on the
  walkways in `quiet_walks` (the SDC's key conflict must be the car)."""
  info = road_map.anchors
  chains = info.chains
  lanes = [l for k in info.arms for end in info.inbound[k] +
           info.outbound[k] for l in chains[end]]
  outer = [l for k in info.arms for l in chains[info.inbound[k][-1]]]
  agents_lib.spawn_background(rng, road_map, agents, occ, lanes,
                              density=density, speed=speed,
                              cyclist_lanes=outer)
  # Arrivals at the arms' ends, which are in view: queues build at lights.
  agents_lib.spawn_entering(rng, road_map, agents,
                            [chains[l][0] for k in info.arms for l in
                             info.inbound[k]],
                            density=density, speed=speed,
                            horizon=NUM_STEPS * traffic.DT)
  _side_street_traffic(rng, road_map, agents)
  for strips in info.parking.values():
    line = np.stack([strips.u * strips.start, strips.u * strips.end])
    line = polyline.resample(line, 0.5)
    fill = float(rng.uniform(0.5, 0.9))
    reach = (0.0, strips.end - strips.start)
    agents_lib.spawn_parked(rng, agents, line, strips.inbound, reach,
                            heading_sign=-1.0, fill=fill)
    agents_lib.spawn_parked(rng, agents, line, strips.outbound, reach,
                            heading_sign=1.0, fill=fill)
  # Pedestrians waiting at or on crosswalks, and walking along sidewalks.
  max_peds = 3 if info.signalled else 2
  for k in info.arms:
    for walk in info.walk[k]:
      count = int(rng.integers(0, max_peds))
      if walk in quiet_walks:
        continue
      for _ in range(count):
        route = agents_lib.walk_route(road_map, walk,
                                      before=float(rng.uniform(1.0, 8.0)))
        agents.append(agents_lib.pedestrian(rng, route,
                                            float(rng.uniform(0.0, 0.8))))
    u = np.array([np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)])
    n = np.array([-u[1], u[0]])
    length = info.spec[k].length
    for lat in (info.half_in[k] + 2.0, -(info.half_out[k] + 2.0)):
      line = polyline.resample(np.stack([u * (info.stop_dist - 2) + lat * n,
                                         u * length + lat * n]), 0.5)
      agents_lib.sidewalk_walkers(rng, agents, line, int(rng.integers(0, 5)))
  _clear_mouths(road_map, agents)


def _green_plan(rng, arms, green_arm, num_steps):
  """A signal plan in which `green_arm`'s group is green at the start."""
  TLS = TrafficLightState
  g = float(rng.uniform(13.0, 20.0))
  start_local = float(rng.uniform(0.0, 1.5))
  t = np.arange(num_steps) * 0.1 + start_local
  plan = {}
  for arm in arms:
    st = np.full(num_steps, TLS.STOP, np.int32)
    if arm % 2 == green_arm % 2:
      st[t < g + 3.0] = TLS.CAUTION
      st[t < g] = TLS.GO
    else:
      st[t >= g + 4.0] = TLS.GO
    plan[arm] = st
  return plan, {'green': g}


# Unprotected lefts: the share of SDCs waiting at the line on green for a
# gap in the oncoming stream (at rest at frame 10), and the step range until
# which they wait.
LEFT_WAITING = 0.4
LEFT_WAIT_UNTIL = (CURRENT_STEP - 5, CURRENT_STEP + 10)


def _waiting_at_line(rng, wait_until):
  """The `_junction_turn` start of an SDC at rest just before its stop line
  (its front half an SDC and the line margin back) until `wait_until`."""
  return (0.0, 2.5 + behaviours.VEHICLE_LINE_MARGIN +
          float(rng.uniform(0.2, 0.8)), int(rng.integers(*wait_until)))


def unprotected_left(rng, mode):
  arms = (0, 1, 2, 3)
  road_map = maps.intersection_map(
      rng, arms=arms, signalled=True, num_steps=NUM_STEPS,
      speed_limit=float(rng.uniform(10.0, 14.0)), left_lanes={0: True},
      n_in={2: int(rng.integers(1, 3))},
      signal_plan=_green_plan(rng, arms, 0, NUM_STEPS), side_streets=True)
  start = (_waiting_at_line(rng, LEFT_WAIT_UNTIL)
           if rng.random() < LEFT_WAITING else None)
  return _junction_turn(rng, road_map, mode, arm=0, turn='left',
                        key_arm=2, key_turn='straight', start=start)


def right_turn(rng, mode):
  signalled = bool(rng.random() < 0.8)
  if signalled:
    arms = (0, 1, 2, 3)
    road_map = maps.intersection_map(
        rng, arms=arms, signalled=True, num_steps=NUM_STEPS,
        speed_limit=float(rng.uniform(10.0, 14.0)), n_out={0: 1},
        signal_plan=_green_plan(rng, arms, 3, NUM_STEPS),
        side_streets=True)
    # With green, the conflicts are the pedestrians crossing the exit arm
    # and the oncoming left turner heading for the same exit lane. Until its
    # decision the SDC does not slow for the walkers (a comfortable SDC that
    # did would reach them late, and yield in the `go` mode too).
    return _junction_turn(rng, road_map, mode, arm=3, turn='right',
                          key_arm=1, key_turn='left', approach_t_gap=0.5)
  arms = (0, 2, 3)
  road_map = maps.intersection_map(
      rng, arms=arms, signalled=False, num_steps=NUM_STEPS,
      speed_limit=float(rng.uniform(10.0, 14.0)), n_out={0: 1},
      side_streets=True)
  return _junction_turn(rng, road_map, mode, arm=3, turn='right', key_arm=2,
                        key_turn='straight')


# Stop-sign junctions: the share of SDCs that start stopped at the line,
# waiting through the history (the log's SDC is stopped at frame 10 in ~1
# of 5 real scenes), and the step range until which they wait.
STOP_SIGN_WAITING = 0.5
STOP_SIGN_WAIT_UNTIL = (CURRENT_STEP - 5, CURRENT_STEP + 10)


# All-way stops: their share of stop-sign scenes; how long a yielding SDC
# waits after its own stop for others to stop and go first (s); when the
# key cross car stops after the SDC (s, inside that time).
ALL_WAY_SHARE = 0.5
ALL_WAY_COURTESY = 3.0
ALL_WAY_KEY_DELAY = (0.5, 2.0)
# Free runs to time the key car's stop to within 1.5 steps.
KEY_TIMING_RUNS = 9


def stop_sign(rng, mode):
  """A two-way stop (or, in `ALL_WAY_SHARE` of scenes, an all-way one):
  the SDC (straight or left) stops at its sign, then must find its turn in
  the cross traffic, which has right of way; a cross car arrives just after
  the SDC could go: `go` before it, or `yield` and follow it."""
  if rng.random() < ALL_WAY_SHARE:
    return _all_way_stop(rng, mode)
  arms = (0, 1, 2, 3)
  road_map = maps.intersection_map(
      rng, arms=arms, signalled=False, num_steps=NUM_STEPS,
      speed_limit=float(rng.uniform(8.0, 12.0)), stop_arms=(0, 2),
      side_streets=True)
  turn = str(rng.choice(['straight', 'left']))
  key_arm = int(rng.choice([1, 3]))
  if rng.random() < STOP_SIGN_WAITING:
    start = _waiting_at_line(rng, STOP_SIGN_WAIT_UNTIL)
  else:
    v0 = float(rng.uniform(3.0, 8.0))
    start = (v0, v0 * float(rng.uniform(1.2, 2.0)) +
             float(rng.uniform(3.0, 6.0)), None)
  # Every arm stops: the stream is kept clear for as long as the SDC's stop
  # and turn take, so the key car is whom it takes turns with.
  return _junction_turn(rng, road_map, mode, arm=0, turn=turn,
                        key_arm=key_arm, key_turn='straight', start=start)


def _all_way_stop(rng, mode):
  """Every car stops at its sign, and they go in the order they stopped
  (`behaviours._stop_turns`). The key cross car stops just after the SDC:
  the `go` SDC takes its turn first; the `yield` SDC waves it through (its
  courtesy), then goes."""
  road_map = maps.intersection_map(
      rng, arms=(0, 1, 2, 3), signalled=False, num_steps=NUM_STEPS,
      speed_limit=float(rng.uniform(8.0, 12.0)), side_streets=True)
  turn = str(rng.choice(['straight', 'left']))
  key_arm = int(rng.choice([1, 3]))
  # It comes to rest at its line about when the log's current frame is,
  # so that its turn (the decision) comes after it.
  v0 = float(rng.uniform(3.0, 5.5))
  start = (v0, v0 * float(rng.uniform(1.4, 1.9)) + float(rng.uniform(2.0, 3.0)),
           None)
  courtesy = ALL_WAY_COURTESY if mode == 'yield' else 0.0
  scene = _junction_turn(rng, road_map, mode, arm=0, turn=turn, key_arm=None,
                         key_turn='straight', start=start,
                         switch={'courtesy': courtesy})
  _place_stopping_key(rng, road_map, scene.agents, scene.interest, arm=0,
                      turn=turn, key_arm=key_arm)
  return scene


def _stop_step(rollout, agent, row, line_s):
  """The first step `agent` (column `row`) is at rest at its stop line at
  arc length `line_s` (the release rule of `behaviours.remember`), or None."""
  front = rollout.s[:, row] + agent.length / 2
  at_rest = np.nonzero((rollout.v[:, row] < behaviours.STOP_SPEED) &
                       (line_s - front < behaviours.STOP_REACH))[0]
  return int(at_rest[0]) if len(at_rest) else None


def _place_stopping_key(rng, road_map, agents, interest, *, arm, turn,
                        key_arm):
  """Adds a key car going straight from `key_arm` whose path crosses the
  SDC's (its `turn` from `arm`), timed to stop at its sign `ALL_WAY_KEY_DELAY` after the SDC stops
  at its own (in the mode-neutral rollout, so the history stays shared)."""
  lanes = road_map.lanes
  sdc = agents[0]
  ranges = sdc.route.lane_ranges()
  src, conn = _connector(road_map, arm, turn)
  neutral = _neutral_rollout(road_map, agents)
  sdc_stop = _stop_step(neutral, sdc, 0, ranges[src][0] + lanes[src].length)
  through = [c for (k, t, s), c in road_map.anchors.connectors.items()
             if k == key_arm and t == 'straight']
  conflict = [c for c in road_map.conflicts if c.lane_a == conn and
              c.lane_b in through]
  if sdc_stop is None or not conflict:
    return
  kc = conflict[0].lane_b
  ksrc = [s for (k, t, s), c in road_map.anchors.connectors.items()
          if c == kc][0]
  key_route = _junction_route(road_map, [ksrc, kc, lanes[kc].successors[0]])
  speed = float(lanes[ksrc].speed_limit)
  v_key = float(speed * rng.uniform(0.8, 1.0))
  line = key_route.lane_ranges()[ksrc][0] + lanes[ksrc].length
  target = sdc_stop + float(rng.uniform(*ALL_WAY_KEY_DELAY)) / traffic.DT
  # Its start is found by bisection on free runs of it alone: the nearer
  # the line it starts, the sooner it stops (too near, it cannot stop).
  key = agents_lib.vehicle(rng, key_route, 2.0, v_key, v_key, role='key')
  far, near = 2.0, line - 5.0
  for _ in range(KEY_TIMING_RUNS):
    key.s0 = (far + near) / 2
    trial = traffic.simulate([key], road_map, int(target) + 60)
    stop = _stop_step(trial, key, 0, line)
    if stop is not None and abs(stop - target) <= 1.5:
      break
    # No stop: it ran past its line (too near), or not yet reached it.
    passed = trial.s[-1, 0] + key.length / 2 > line
    if (stop is None and passed) or (stop is not None and stop < target):
      near = key.s0
    else:
      far = key.s0
  else:
    return
  agents[:] = _clear_key_lane(agents, key_route, key.s0,
                              key.s0 - v_key * 3.0 - 5.0)
  agents.append(key)
  interest.append(len(agents) - 1)


def _junction_route(road_map, lane_ids):
  """The route along `lane_ids` (an inbound segment, a connector, an
  outbound segment), from the start of the inbound lane's chain of
  segments to the end of the outbound lane's."""
  chains = road_map.anchors.chains
  first, last = lane_ids[0], lane_ids[-1]
  up, down = chains.get(first, [first]), chains.get(last, [last])
  seq = up[:up.index(first)] + list(lane_ids) + down[down.index(last) + 1:]
  return traffic.route_from_lanes(road_map.lanes, seq)


def _connector(road_map, arm, turn, lane=None):
  for (k, t, src), cid in road_map.anchors.connectors.items():
    if k == arm and t == turn and (lane is None or src == lane):
      return src, cid
  raise KeyError((arm, turn))


def _junction_turn(rng, road_map, mode, *, arm, turn, key_arm, key_turn,
                   start=None, clear_steps=90, approach_t_gap=3.0,
                   switch=None):
  """`start`: the SDC's (speed, distance to its stop line, step until
  which it waits at the line or None), instead of the default approach.
  `clear_steps`: how long after the current frame the SDC's conflict zones
  are kept clear of background streams (to the log's end: a comfortable
  SDC that slowed early for a stream found no gap in it).
  `approach_t_gap`: the SDC's gap acceptance until its decision.
  `switch`: more of the SDC's parameters its decision changes."""
  maps.finalize(road_map)
  info = road_map.anchors
  lanes = road_map.lanes
  agents, occ = [], _occupancy(road_map)
  src, conn = _connector(road_map, arm, turn)
  dst = lanes[conn].successors[0]
  route = _junction_route(road_map, [src, conn, dst])
  if start is None:
    v0 = float(rng.uniform(5.0, 9.0))
    # At the current frame (3 s in) the SDC is ~1-3 s from its stop line
    # (green), or has about come to rest at its stop sign.
    d_stop = (v0 * 3.0 + float(rng.uniform(4.0, 16.0)) if info.signalled
              else v0 * 1.5 + float(rng.uniform(6.0, 12.0)))
    wait_until = None
  else:
    v0, d_stop, wait_until = start
  s0 = route.lane_ranges()[src][0] + lanes[src].length - d_stop
  speed = float(lanes[src].speed_limit)
  sdc = _sdc(rng, route, s0, v0, speed,
             switch={'step': CURRENT_STEP, 't_gap': _T_GAP[mode],
                     **(switch or {})},
             t_gap=approach_t_gap)
  if wait_until is not None:
    sdc.hold = (_rest_line(sdc), 0, wait_until)
  agents.append(sdc)
  _register(occ, route, s0, sdc, back=8.0, front=d_stop)
  interest = []
  # Pedestrians about to cross the SDC's exit arm.
  exit_arm = {'left': (arm + 3) % 4, 'right': (arm + 1) % 4,
              'straight': (arm + 2) % 4}[turn]
  if info.signalled:
    walks = info.walk[exit_arm]
    # The key pedestrians walk from the kerb by the SDC's exit lane (walk 0
    # starts on the outbound side); their run-up is timed below.
    rng.integers(2)
    w = walks[0]
    for _ in range(int(rng.integers(1, 3))):
      route_p = agents_lib.walk_route(road_map, w,
                                      before=float(rng.uniform(0.5, 2.0)))
      agents.append(agents_lib.pedestrian(rng, route_p,
                                          float(rng.uniform(0.0, 1.5))))
      interest.append(len(agents) - 1)
    key_walk = w
  # The SDC's crosswalks carry only the key pedestrians (signalled) or none:
  # a stream of background walkers would hold its turn past the log's end.
  quiet = (info.walk[exit_arm] if info.signalled else
           info.walk[exit_arm] + info.walk[arm])
  _intersection_background(rng, road_map, agents, occ, speed,
                           density=float(rng.uniform(3.0, 8.0)),
                           quiet_walks=quiet)
  neutral = _clear_conflict_stream(road_map, agents, [conn], clear_steps)
  if info.signalled:
    # Timed on the SDC's arrival without them (on their short run-ups they
    # would hold it at the crosswalk, and its arrival would come late).
    unhindered = _neutral_rollout(road_map, [a for i, a in enumerate(agents)
                                             if i not in interest])
    timed = _time_key_pedestrians(rng, road_map, agents, conn, key_walk,
                                  interest[:], unhindered)
    neutral = neutral if timed is unhindered else None
  if key_arm is not None:
    _add_timed_key(rng, road_map, agents, conn, src, key_arm, key_turn,
                   speed, interest, neutral)
  return Scene(road_map, agents, interest)


def _clear_conflict_stream(road_map, agents, sdc_lanes, horizon_steps,
                           kinds=(lane_graph.CROSS, lane_graph.MERGE)):
  """Removes the background vehicles that would reach a conflict zone (of
  `kinds`: crossing or merge) of the SDC's `sdc_lanes` between 1 s before
  the current frame and `horizon_steps` after it.

  Unbroken streams on the conflicting lanes would hold the SDC's turn past
  the log's end whatever its decision; with them gone, the turn's key
  conflict is the timed key car (`_place_timed_key`, placed afterwards).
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
    first = _neutral_rollout(road_map, agents)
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


def _neutral_rollout(road_map, agents) -> traffic.Rollout:
  """The rollout with the SDC's decision switch off: what both modes share,
  so placements timed on it keep the history mode-independent."""
  sdc = agents[0]
  switch, sdc.switch = sdc.switch, None
  try:
    return traffic.simulate(agents, road_map, NUM_STEPS)
  finally:
    sdc.switch = switch


def _time_key_pedestrians(rng, road_map, agents, conn, walk, peds,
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
           _neutral_rollout(road_map, agents))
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


def _add_timed_key(rng, road_map, agents, conn, src, key_arm, key_turn, speed,
                   interest, neutral=None):
  """Junction families: the key car is the `key_turn` mover from `key_arm`
  whose path conflicts with the SDC's connector `conn`."""
  info = road_map.anchors
  lanes = road_map.lanes
  through = [c for (k, t, s), c in info.connectors.items()
             if k == key_arm and t == key_turn]
  conflict = [c for c in road_map.conflicts if c.lane_a == conn and
              c.lane_b in through]
  if not conflict:
    return
  kc = conflict[0].lane_b
  ksrc = [s for (k, t, s), c in info.connectors.items() if c == kc][0]
  kroute = _junction_route(road_map, [ksrc, kc, lanes[kc].successors[0]])
  _place_timed_key(rng, road_map, agents, conflict[0], kroute, speed,
                   interest, neutral=neutral)


def _place_timed_key(rng, road_map, agents, conflict, key_route, speed,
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
           _neutral_rollout(road_map, agents))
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
  agents[:] = _clear_key_lane(agents, key_route, key_s, f_s)
  agents.append(key)
  interest.append(len(agents) - 1)
  if f_s > 2.0:
    agents.append(agents_lib.vehicle(rng, key_route, f_s, v_key, v_key))


def _clear_key_lane(agents, key_route, key_s, back_s):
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


BUILDERS = {
    'unprotected_left': unprotected_left,
    'right_turn': right_turn,
    'u_turn': u_turn,
    'lead_brake': lead_brake,
    'cut_in': cut_in,
    'merge': merge,
    'pass_stopped': pass_stopped,
    'cruise': cruise,
    'stop_sign': stop_sign,
    'parked_street': parked_street,
    'crosswalk': crosswalk,
    'freeway_merge': freeway_merge,
}


def build(family: str, rng: np.random.Generator, mode: str) -> Scene:
  """Builds a canonical-frame scene (map + agents) of `family` in `mode`."""
  if family not in BUILDERS:
    raise ValueError(f'unknown scenario family {family!r}; expected one of '
                     f'{FAMILIES}')
  if mode not in MODES[family]:
    raise ValueError(f'unknown mode {mode!r} for family {family!r}; expected '
                     f'one of {MODES[family]}')
  scene = BUILDERS[family](rng, mode)
  if not scene.road_map.conflicts:
    maps.finalize(scene.road_map)
  return dataclasses.replace(scene, family=family, mode=mode,
                             view_radius=float(rng.uniform(75.0, 110.0)))
