"""The `u_turn` family: a U-turn through a median opening, ahead of or
behind the key car on the inner opposite lane."""

from __future__ import annotations

from cplanner_jax.scenarios import maps, traffic
from cplanner_jax.scenarios.families.common import (
    CURRENT_STEP, NUM_STEPS, T_GAP, Scene, clear_conflict_stream,
    corridor_background, corridor_route, draw_corridor, lane_seq, make_sdc,
    occupancy, place_timed_key, register)


def u_turn(rng, mode):
  road_map, speed = draw_corridor(rng, n_fwd_range=(1, 2), uturn=True,
                                  median=True, n_bwd=2, curved=False)
  agents, occ = [], occupancy(road_map)
  opening = road_map.anchors.uturn
  corridor = road_map.anchors.corridor
  lanes = road_map.lanes
  before_lanes = lane_seq(corridor.fwd[0])
  before = before_lanes[:before_lanes.index(opening.from_lane) + 1]
  after_lanes = lane_seq(corridor.bwd[-1])
  after = after_lanes[after_lanes.index(opening.to_lane):]
  route = traffic.route_from_lanes(lanes, before + [opening.lane] + after)
  u_s = sum(lanes[l].length for l in before)
  v0 = float(rng.uniform(6.0, 10.0))
  # At the current frame (3 s in) the SDC is ~1-3 s from the opening, so
  # that the slow U-turn itself (~5 s) fits in the log.
  s0 = u_s - v0 * 3.0 - float(rng.uniform(3.0, 12.0))
  sdc = make_sdc(rng, route, s0, v0, min(speed, 12.0),
                 switch={'step': CURRENT_STEP, 't_gap': T_GAP[mode]}, t_gap=3.0)
  agents.append(sdc)
  register(occ, route, s0, sdc, back=10.0, front=u_s - s0)
  corridor_background(rng, road_map, agents, occ, speed,
                      density=float(rng.uniform(2.0, 4.0)))
  maps.finalize(road_map)
  neutral = clear_conflict_stream(road_map, agents, [opening.lane],
                                  NUM_STEPS - CURRENT_STEP)
  inner_b = corridor_route(road_map, corridor.bwd[0])
  inner_lanes = set(lane_seq(corridor.bwd[0]))
  conflict = [c for c in road_map.conflicts if c.lane_a == opening.lane and
              c.lane_b in inner_lanes]
  interest = []
  if conflict:
    # The U-turn crawls through the zone (~3 m/s): the borderline gap is
    # later than at a junction.
    place_timed_key(rng, road_map, agents, conflict[0], inner_b, speed,
                    interest, v_factor=(0.7, 0.9), delta=(3.0, 5.0),
                    neutral=neutral)
  return Scene(road_map, agents, interest)
