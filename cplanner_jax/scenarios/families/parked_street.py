"""The `parked_street` family: a narrow two-way street lined with parked
cars, a double-parked van in the SDC's lane and an oncoming car; the SDC
creeps past beside it or waits behind the van."""

from __future__ import annotations

import numpy as np

from cplanner_jax.data import libm
from cplanner_jax.scenarios import agents as agents_lib
from cplanner_jax.scenarios import maps, polyline, traffic
from cplanner_jax.scenarios.families.common import (
    CURRENT_STEP, Scene, corridor_background, corridor_route, draw_corridor,
    make_sdc, neutral_rollout, occupancy, register)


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
  normal = np.stack([-libm.sin(route.heading), libm.cos(route.heading)], -1)
  return traffic.Route(route.xy + lateral[:, None] * normal, route.lane1,
                       route.lane1_s, route.lane2, route.lane2_s)


def parked_street(rng, mode):
  """A narrow two-way street lined with parked cars: a double-parked van
  juts into the SDC's lane, an oncoming car arrives as the SDC reaches it.
  `creep` squeezes past slowly beside the oncoming car, `wait` stops behind
  the van until it has passed."""
  road_map, speed = draw_corridor(
      rng, n_fwd_range=(1, 1), n_bwd=1, median=False, parking=(True, True),
      lane_width=(3.3, 3.6), speed=float(rng.uniform(7.0, 10.0)), bike=False)
  agents, occ = [], occupancy(road_map)
  corridor = road_map.anchors.corridor
  w = corridor.lane_width
  route = corridor_route(road_map, corridor.fwd[0])
  v0 = float(speed * rng.uniform(0.7, 1.0))
  s0 = float(rng.uniform(35.0, 60.0))
  # The SDC reaches the van 4-6 s after the current frame, so that a wait
  # before the nudge brakes gently.
  van_length = float(rng.uniform(5.5, 6.8))
  van_width = float(rng.uniform(2.0, 2.2))
  van_s = s0 + v0 * (3.0 + float(rng.uniform(4.0, 6.0))) + van_length / 2
  sdc = make_sdc(rng, route, s0, v0, speed)
  protrusion = float(rng.uniform(*VAN_PROTRUSION))
  nudge = max(protrusion - (w - sdc.width) / 2 +
              float(rng.uniform(*SQUEEZE_CLEARANCE)), 0.0)
  van_from, van_to = van_s - van_length / 2 - 2.0, van_s + van_length / 2 + 1.0
  sdc.route = _nudged(route, van_from, van_to, nudge)
  agents.append(sdc)
  register(occ, route, s0, sdc, back=12.0, front=van_s - s0 + 20.0)
  xy, head = route.at(van_s)
  normal = np.array([-libm.sin(head), libm.cos(head)])
  lateral = -(w / 2) + protrusion - van_width / 2
  van = traffic.Agent(kind='vehicle', length=van_length, width=van_width,
                      height=float(rng.uniform(2.3, 2.8)),
                      xy=xy + lateral * normal, yaw=float(head),
                      role='double_parked')
  oncoming = corridor_route(road_map, corridor.bwd[0])
  corridor_background(rng, road_map, agents, occ, speed,
                      density=float(rng.uniform(2.0, 5.0)))
  # The parked row gives way to the van.
  agents[:] = [a for a in agents if a.role != 'parked' or a.kind ==
               'pedestrian' or np.linalg.norm(a.xy - van.xy) > van_length]
  agents.append(van)
  key = None
  # The oncoming lane is clear around the squeeze but for the key car,
  # which reaches the van within 1.5 s of the SDC (mode-neutral timing).
  first = neutral_rollout(road_map, agents)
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
