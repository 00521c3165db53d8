"""Junction families: `unprotected_left`, `right_turn` and `stop_sign`
(a two-way or an all-way stop).

Each is the SDC's turn through an `intersection_map` (`_junction_turn`),
with a key car timed to reach the SDC's conflict zone just after it would
(a borderline gap: `go` first, or `yield`), and, at signals, key
pedestrians on its exit crosswalk.
"""

from __future__ import annotations

import numpy as np

from cplanner_jax.data import libm
from cplanner_jax.data.datatypes import TrafficLightState
from cplanner_jax.scenarios import agents as agents_lib
from cplanner_jax.scenarios import behaviours, maps, polyline, traffic
from cplanner_jax.scenarios.families.common import (
    CURRENT_STEP, NUM_STEPS, T_GAP, Scene, clear_conflict_stream,
    clear_key_lane, clear_mouths, make_sdc, neutral_rollout, occupancy,
    place_timed_key, register, rest_line, side_street_traffic,
    time_key_pedestrians)


def _intersection_background(rng, road_map, agents, occ, speed, density,
                             quiet_walks=()):
  """Traffic, parked cars and pedestrians; no pedestrians start on the
  walkways in `quiet_walks` (the SDC's key conflict must be the car)."""
  junction = road_map.anchors
  chains = junction.chains
  lanes = [l for k in junction.arms for end in junction.inbound[k] +
           junction.outbound[k] for l in chains[end]]
  outer = [l for k in junction.arms for l in chains[junction.inbound[k][-1]]]
  agents_lib.spawn_background(rng, road_map, agents, occ, lanes,
                              density=density, speed=speed,
                              cyclist_lanes=outer)
  # Arrivals at the arms' ends, which are in view: queues build at lights.
  agents_lib.spawn_entering(rng, road_map, agents,
                            [chains[l][0] for k in junction.arms for l in
                             junction.inbound[k]],
                            density=density, speed=speed,
                            horizon=NUM_STEPS * traffic.DT)
  side_street_traffic(rng, road_map, agents)
  for strips in junction.parking.values():
    line = np.stack([strips.u * strips.start, strips.u * strips.end])
    line = polyline.resample(line, 0.5)
    fill = float(rng.uniform(0.5, 0.9))
    reach = (0.0, strips.end - strips.start)
    agents_lib.spawn_parked(rng, agents, line, strips.inbound, reach,
                            heading_sign=-1.0, fill=fill)
    agents_lib.spawn_parked(rng, agents, line, strips.outbound, reach,
                            heading_sign=1.0, fill=fill)
  # Pedestrians waiting at or on crosswalks, and walking along sidewalks.
  max_peds = 3 if junction.signalled else 2
  for k in junction.arms:
    for walk in junction.walk[k]:
      count = int(rng.integers(0, max_peds))
      if walk in quiet_walks:
        continue
      for _ in range(count):
        route = agents_lib.walk_route(road_map, walk,
                                      before=float(rng.uniform(1.0, 8.0)))
        agents.append(agents_lib.pedestrian(rng, route,
                                            float(rng.uniform(0.0, 0.8))))
    u = np.array([libm.cos(k * np.pi / 2), libm.sin(k * np.pi / 2)])
    n = np.array([-u[1], u[0]])
    length = junction.spec[k].length
    for lat in (junction.half_in[k] + 2.0, -(junction.half_out[k] + 2.0)):
      line = polyline.resample(np.stack([u * (junction.stop_dist - 2) + lat * n,
                                         u * length + lat * n]), 0.5)
      agents_lib.sidewalk_walkers(rng, agents, line, int(rng.integers(0, 5)))
  clear_mouths(road_map, agents)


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
  SDC's (its `turn` from `arm`), timed to stop at its sign
  `ALL_WAY_KEY_DELAY` after the SDC stops at its own (in the mode-neutral
  rollout, so the history stays shared)."""
  lanes = road_map.lanes
  sdc = agents[0]
  ranges = sdc.route.lane_ranges()
  src, conn = _connector(road_map, arm, turn)
  neutral = neutral_rollout(road_map, agents)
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
  agents[:] = clear_key_lane(agents, key_route, key.s0,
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
  junction = road_map.anchors
  lanes = road_map.lanes
  agents, occ = [], occupancy(road_map)
  src, conn = _connector(road_map, arm, turn)
  dst = lanes[conn].successors[0]
  route = _junction_route(road_map, [src, conn, dst])
  if start is None:
    v0 = float(rng.uniform(5.0, 9.0))
    # At the current frame (3 s in) the SDC is ~1-3 s from its stop line
    # (green), or has about come to rest at its stop sign.
    d_stop = (v0 * 3.0 + float(rng.uniform(4.0, 16.0)) if junction.signalled
              else v0 * 1.5 + float(rng.uniform(6.0, 12.0)))
    wait_until = None
  else:
    v0, d_stop, wait_until = start
  s0 = route.lane_ranges()[src][0] + lanes[src].length - d_stop
  speed = float(lanes[src].speed_limit)
  sdc = make_sdc(rng, route, s0, v0, speed,
                 switch={'step': CURRENT_STEP, 't_gap': T_GAP[mode],
                     **(switch or {})},
             t_gap=approach_t_gap)
  if wait_until is not None:
    sdc.hold = (rest_line(sdc), 0, wait_until)
  agents.append(sdc)
  register(occ, route, s0, sdc, back=8.0, front=d_stop)
  interest = []
  # Pedestrians about to cross the SDC's exit arm.
  exit_arm = {'left': (arm + 3) % 4, 'right': (arm + 1) % 4,
              'straight': (arm + 2) % 4}[turn]
  if junction.signalled:
    walks = junction.walk[exit_arm]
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
  quiet = (junction.walk[exit_arm] if junction.signalled else
           junction.walk[exit_arm] + junction.walk[arm])
  _intersection_background(rng, road_map, agents, occ, speed,
                           density=float(rng.uniform(3.0, 8.0)),
                           quiet_walks=quiet)
  neutral = clear_conflict_stream(road_map, agents, [conn], clear_steps)
  if junction.signalled:
    # Timed on the SDC's arrival without them (on their short run-ups they
    # would hold it at the crosswalk, and its arrival would come late).
    unhindered = neutral_rollout(road_map, [a for i, a in enumerate(agents)
                                             if i not in interest])
    timed = time_key_pedestrians(rng, road_map, agents, conn, key_walk,
                                 interest[:], unhindered)
    neutral = neutral if timed is unhindered else None
  if key_arm is not None:
    _add_timed_key(rng, road_map, agents, conn, src, key_arm, key_turn,
                   speed, interest, neutral)
  return Scene(road_map, agents, interest)


def _add_timed_key(rng, road_map, agents, conn, src, key_arm, key_turn, speed,
                   interest, neutral=None):
  """Junction families: the key car is the `key_turn` mover from `key_arm`
  whose path conflicts with the SDC's connector `conn`."""
  junction = road_map.anchors
  lanes = road_map.lanes
  through = [c for (k, t, s), c in junction.connectors.items()
             if k == key_arm and t == key_turn]
  conflict = [c for c in road_map.conflicts if c.lane_a == conn and
              c.lane_b in through]
  if not conflict:
    return
  kc = conflict[0].lane_b
  ksrc = [s for (k, t, s), c in junction.connectors.items() if c == kc][0]
  kroute = _junction_route(road_map, [ksrc, kc, lanes[kc].successors[0]])
  place_timed_key(rng, road_map, agents, conflict[0], kroute, speed,
                  interest, neutral=neutral)
