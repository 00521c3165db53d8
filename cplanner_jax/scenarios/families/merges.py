"""Merge families: `merge` (a lane drop on a city corridor) and
`freeway_merge` (an on-ramp onto a divided freeway). The SDC's lane ends
in a taper: it merges ahead of the key car in the lane beside, or behind
it."""

from __future__ import annotations

from cplanner_jax.scenarios import maps, traffic
from cplanner_jax.scenarios.families.common import (
    CURRENT_STEP, T_GAP, Scene, corridor_background, corridor_route,
    draw_corridor, make_sdc, occupancy, place_timed_key, register)


# Freeway traffic (vehicles per 100 m of lane): sparser than the city's.
FREEWAY_DENSITY = (2.0, 3.5)
# Merging at speed: the gap acceptance (s) of each decision, and when the
# key car reaches the taper after the SDC would (s). Drivers on a ramp take
# shorter gaps than the city's, and a yielding SDC slots in right behind
# the key car rather than waiting for a long gap in the stream.
FREEWAY_T_GAP = {'ahead': 0.8, 'behind': 2.5}
FREEWAY_KEY_DELAY = (1.2, 2.2)


def merge(rng, mode, freeway=False):
  """The SDC's lane ends in a taper: it merges `ahead` of the key car in
  the lane beside, or `behind` it."""
  if freeway:
    road_map, speed = draw_corridor(
        rng, n_fwd_range=(2, 3), merge=True, curved=False, median=True,
        n_bwd=int(rng.integers(2, 4)), lane_width=(3.6, 3.8), freeway=True)
  else:
    road_map, speed = draw_corridor(rng, n_fwd_range=(1, 2), merge=True,
                                    curved=False)
  agents, occ = [], occupancy(road_map)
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
  t_gap = (FREEWAY_T_GAP if freeway else T_GAP)[mode]
  sdc = make_sdc(rng, route, max(s0, 10.0), v0, speed,
                 switch={'step': CURRENT_STEP, 't_gap': t_gap},
                 t_gap=FREEWAY_T_GAP['behind'] if freeway else 3.0)
  agents.append(sdc)
  register(occ, route, sdc.s0, sdc, back=10.0, front=20.0)
  main_route = corridor_route(road_map, target_segs)
  corridor_background(rng, road_map, agents, occ, speed,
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
    place_timed_key(rng, road_map, agents, conflict[0], main_route, speed,
                    interest, v_factor=(0.75, 0.95),
                    delta=FREEWAY_KEY_DELAY if freeway else (1.5, 3.5))
  return Scene(road_map, agents, interest)


def freeway_merge(rng, mode):
  """An on-ramp joining a divided freeway at 22-30 m/s: `merge` at
  speed, freeway lanes (WOMD type 1), no parking or pedestrians."""
  return merge(rng, mode, freeway=True)
