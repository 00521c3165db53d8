"""The `crosswalk` family: a mid-block zebra crossing, passed before the
key pedestrians step on (`go`) or yielded at (`yield`)."""

from __future__ import annotations

import numpy as np

from cplanner_jax.scenarios import agents as agents_lib
from cplanner_jax.scenarios import maps
from cplanner_jax.scenarios.families.common import (
    CURRENT_STEP, T_GAP, Scene, corridor_background, corridor_route,
    draw_corridor, make_sdc, neutral_rollout, occupancy, register,
    time_key_pedestrians)


def _lane_s_at(road_map, segs, station):
  """Arc length along a lane sequence at a reference station."""
  total = 0.0
  for i0, i1, lane in segs:
    if station <= i1:
      return total + road_map.lanes[lane].s[max(station - i0, 0)]
    total += road_map.lanes[lane].length
  return total


def crosswalk(rng, mode):
  """A mid-block zebra crossing: pedestrians step onto it just after the
  SDC would reach it; `go` passes first, `yield` stops and lets them
  cross."""
  road_map, speed = draw_corridor(rng, n_fwd_range=(1, 2), median=False,
                                  crosswalk=True)
  maps.finalize(road_map)
  agents, occ = [], occupancy(road_map)
  corridor = road_map.anchors.corridor
  zebra = road_map.anchors.crosswalk
  lane_index = int(rng.integers(len(corridor.fwd)))
  segs = corridor.fwd[lane_index]
  route = corridor_route(road_map, segs)
  station_s = _lane_s_at(road_map, segs, zebra.station)
  v0 = float(speed * rng.uniform(0.75, 1.0))
  # The SDC reaches the crossing 3-5 s after the current frame: a yield
  # brakes at ~1.5 m/s^2, not hard.
  s0 = max(station_s - v0 * (3.0 + float(rng.uniform(3.0, 5.0))), 10.0)
  # Until its decision the SDC does not slow for walkers still on the kerb
  # (a short gap acceptance), so the key walkers' timing holds.
  sdc = make_sdc(rng, route, s0, v0, speed,
                 switch={'step': CURRENT_STEP, 't_gap': T_GAP[mode]}, t_gap=0.5)
  agents.append(sdc)
  # Nothing ahead of the SDC in its lane hides the decision.
  register(occ, route, s0, sdc, back=12.0, front=station_s - s0 + 30.0)
  walk = zebra.walk[0]
  peds = [agents_lib.pedestrian(rng, agents_lib.walk_route(
      road_map, walk, before=float(rng.uniform(0.5, 2.0))),
                                float(rng.uniform(0.0, 1.0)))
          for _ in range(int(rng.integers(1, 3)))]
  agents.extend(peds)
  corridor_background(rng, road_map, agents, occ, speed,
                      density=float(rng.uniform(3.0, 7.0)))
  # No car parks on the crossing or just before it.
  centre = corridor.ref[zebra.station]
  agents[:] = [a for a in agents if a.role != 'parked' or a.kind ==
               'pedestrian' or np.linalg.norm(a.xy - centre) > 9.0]
  interest = [i for i, a in enumerate(agents) if any(a is p for p in peds)]
  conn = int(route.lane1[np.searchsorted(route.s, station_s)])
  # The SDC's arrival is timed without the key walkers (left on their
  # short run-ups they would hold it at the crossing).
  unhindered = neutral_rollout(road_map, [a for i, a in enumerate(agents)
                                           if i not in interest])
  time_key_pedestrians(rng, road_map, agents, conn, walk, interest,
                       unhindered)
  return Scene(road_map, agents, interest)
