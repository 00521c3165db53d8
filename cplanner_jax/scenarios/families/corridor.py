"""Corridor families: `cruise`, `lead_brake`, `cut_in`, `pass_stopped`.

The SDC drives along a corridor's lane (2-3 lanes for the three that
change lanes or are cut in on); its decision is its speed, a lane change,
or whether to pass.
"""

from __future__ import annotations

import numpy as np

from cplanner_jax.scenarios import agents as agents_lib
from cplanner_jax.scenarios import polyline, traffic
from cplanner_jax.scenarios.families.common import (
    CURRENT_STEP, NUM_STEPS, Scene, corridor_background, corridor_route,
    draw_corridor, make_sdc, neutral_rollout, occupancy, register, rest_line)


def _corridor_sdc_setup(rng, road_map, speed, lane_index):
  corridor = road_map.anchors.corridor
  segs = corridor.fwd[lane_index]
  route = corridor_route(road_map, segs)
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
    register(occ, route, car.s0, car, back=0.0, front=0.0)
  register(occ, route, queue[-1].s0, queue[-1], back=0.0, front=30.0)
  # The head first; the SDC starts after the current frame, so every log's
  # SDC is at rest at frame 10.
  followers = queue[::-1] + [sdc]
  for car in followers:
    car.hold = (rest_line(car), 0, release)
    release += int(rng.integers(*QUEUE_REACTION))
  sdc.hold = (sdc.hold[0], 0, max(sdc.hold[2], CURRENT_STEP + 1) +
              hesitation)
  agents.extend(queue)


def cruise(rng, mode):
  road_map, speed = draw_corridor(rng)
  agents, occ = [], occupancy(road_map)
  corridor = road_map.anchors.corridor
  lane = int(rng.integers(len(corridor.fwd)))
  route, s0, v0 = _corridor_sdc_setup(rng, road_map, speed, lane)
  queued = bool(rng.random() < CRUISE_QUEUED)
  factor = float(rng.uniform(0.55, 0.7)) if mode == 'slow' else float(
      rng.uniform(1.0, 1.15))
  sdc = make_sdc(rng, route, s0, 0.0 if queued else v0, speed,
                 switch={'step': CURRENT_STEP, 'v_desired': speed * factor})
  agents.append(sdc)
  if queued:
    sdc.accel = float(rng.uniform(*QUEUE_START_ACCEL))
    register(occ, route, s0, sdc, back=12.0, front=0.0)
    _queue_ahead(rng, route, sdc, speed, agents, occ,
                 QUEUE_HESITATION if mode == 'slow' else 0)
  else:
    register(occ, route, s0, sdc, back=12.0, front=30.0 + speed * 3)
  corridor_background(rng, road_map, agents, occ, speed,
                      density=float(rng.uniform(4.0, 9.0)))
  return Scene(road_map, agents, [])


def _multi_lane_start(rng):
  """The opening the 2-3 lane corridor families share.

  Returns the map, its speed limit, the SDC's route, the route of a lane
  beside it, and the SDC's start (arc length, speed) on its route. The draws
  from `rng` come in one fixed order, so each family's scene is unchanged.
  """
  road_map, speed = draw_corridor(rng, n_fwd_range=(2, 3))
  lanes = road_map.anchors.corridor.fwd
  lane = int(rng.integers(len(lanes)))
  other = lane + 1 if lane + 1 < len(lanes) else lane - 1
  route, s0, v0 = _corridor_sdc_setup(rng, road_map, speed, lane)
  return road_map, speed, route, corridor_route(road_map, lanes[other]), s0, v0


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
  out = neutral_rollout(road_map, agents)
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
  register(occ, route, lead.s0, lead, back=0.0,
           front=blocker.s0 - lead.s0 + 10.0)


def lead_brake(rng, mode):
  road_map, speed, route, neighbour, s0, v0 = _multi_lane_start(rng)
  agents, occ = [], occupancy(road_map)
  v0 = speed * 0.9
  sdc = make_sdc(rng, route, s0, v0, speed,
                 headway=float(rng.uniform(1.2, 1.6)))
  agents.append(sdc)
  gap = float(v0 * rng.uniform(1.3, 2.0) + 4.0)
  lead_s = s0 + gap + 5.0
  brake_step = CURRENT_STEP + int(rng.integers(3, 20))
  lead = agents_lib.vehicle(rng, route, lead_s, v0, speed, role='lead')
  lead.length = float(min(lead.length, 5.2))
  lead.brake = (brake_step, float(rng.uniform(4.0, 6.0)),
                float(rng.choice([0.0, 0.3 * v0])))
  agents.append(lead)
  register(occ, route, s0, sdc, back=12.0, front=0.0)
  register(occ, route, lead_s, lead, back=0.0, front=25.0)
  if lead.brake[2] == 0.0:
    _block_lead(rng, road_map, agents, occ, route)
  # The neighbouring lane is kept clear near the SDC (whatever the mode) so
  # that the lane change is possible.
  _keep_beside_clear(occ, route, s0, neighbour, back=35.0, front=70.0)
  if mode == 'change':
    sdc.lane_change = {'step': brake_step + 4, 'target': neighbour,
                       'length': max(22.0, 2.2 * v0)}
  corridor_background(rng, road_map, agents, occ, speed,
                      density=float(rng.uniform(4.0, 8.0)))
  return Scene(road_map, agents, [1])


def cut_in(rng, mode):
  road_map, speed, route, neighbour, s0, v0 = _multi_lane_start(rng)
  agents, occ = [], occupancy(road_map)
  sdc = make_sdc(rng, route, s0, v0, speed)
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
  register(occ, route, s0, sdc, back=12.0, front=45.0)
  register(occ, neighbour, cut_s, cutter, back=25.0, front=15.0)
  # Drawn in both modes so that the rest of the scene is the same.
  cut_step = CURRENT_STEP + int(rng.integers(2, 15))
  cut_length = float(rng.uniform(14.0, 22.0))
  if mode == 'cut':
    cutter.lane_change = {'step': cut_step, 'target': route,
                          'length': cut_length}
  corridor_background(rng, road_map, agents, occ, speed,
                      density=float(rng.uniform(4.0, 8.0)))
  return Scene(road_map, agents, [1])


def pass_stopped(rng, mode):
  road_map, speed, route, neighbour, s0, v0 = _multi_lane_start(rng)
  agents, occ = [], occupancy(road_map)
  v0 = min(v0, 12.0)
  sdc = make_sdc(rng, route, s0, v0, min(speed, 12.0))
  agents.append(sdc)
  stop_s = s0 + v0 * 3.0 + float(rng.uniform(45.0, 70.0))
  stopped = agents_lib.vehicle(rng, route, stop_s, 0.0, 0.0, role='stopped',
                               frozen=True)
  agents.append(stopped)
  register(occ, route, s0, sdc, back=12.0, front=0.0)
  register(occ, route, stop_s, stopped, back=0.0, front=20.0)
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
  corridor_background(rng, road_map, agents, occ, speed,
                      density=float(rng.uniform(4.0, 8.0)))
  return Scene(road_map, agents, [1])
