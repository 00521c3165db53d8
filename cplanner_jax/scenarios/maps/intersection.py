"""`intersection_map`: a 4-way or T junction with WOMD semantics.

Straight arms with dedicated left-turn lanes, crosswalks, and either
traffic lights (phases over the whole log) or stop signs; optionally side
streets and driveways along the arms' kerbs. The steps below run in a fixed
order: each draws from the generator in turn, and lanes are numbered in the
order they are added, so the order is part of the output.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from shapely import geometry, ops

from cplanner_jax.data import libm
from cplanner_jax.data.datatypes import MapType, TrafficLightState
from cplanner_jax.scenarios import polyline
from cplanner_jax.scenarios.maps import anchors as anchors_lib
from cplanner_jax.scenarios.maps import side_streets as side_lib
from cplanner_jax.scenarios.maps.geometry import (CURB_RADIUS, SPACING,
                                                   close_corners, road_edges)
from cplanner_jax.scenarios.maps.road_map import (LaneBook, RoadMap,
                                                  TrafficLight)


@dataclasses.dataclass
class _Arm:
  """What one arm adds to the map: its lane segments at the junction
  (`inbound`, `outbound`), its crosswalk's walkways (`walk`), its side
  streets, and its pieces of the map's lists, in the map's order."""

  inbound: list
  outbound: list
  walk: tuple
  streets: list
  strips: list
  caps: list
  lines: list
  stops: list
  crosswalks: list


def intersection_map(rng, *, arms=(0, 1, 2, 3), signalled=True,
                     lane_width=3.5, num_steps=121, arm_length=None,
                     speed_limit=12.0, left_lanes=None, n_in=None, n_out=None,
                     parking=None, signal_plan=None, stop_arms=None,
                     side_streets=False) -> RoadMap:
  """A 4-way (or T, with three `arms`) junction centred at the origin.

  Arm k points along angle k * 90 degrees. Vehicles drive on the right:
  inbound lanes lie left of the arm's outward direction. With `signalled`,
  every inbound lane has a light with a two-phase plan (arms 0/2 vs 1/3,
  permitted left turns; `signal_plan`: `(arm -> states [num_steps], its
  parameters)` instead of a drawn one); otherwise all-way stop signs
  (4-way) or a stop on the stem (T: the arm opposite the missing one), or
  stop signs on `stop_arms` only (a two-way stop: the other arms have right
  of way). With `side_streets`, the arms meet side streets and driveways
  along their kerbs (right turns in and out only), so the junction sits in
  a street network; each arm's lanes then split into segments (the anchors'
  `chains`; `inbound` and `outbound` name the segments at the junction).

  Returns a `RoadMap` whose anchors are `IntersectionAnchors`.
  """
  arms = tuple(arms)
  stem = (None if len(arms) == 4 else
          [a for a in arms if (a + 2) % 4 not in arms][0])
  spec = _arm_specs(rng, arms, stem, left_lanes or {}, n_in or {},
                    n_out or {}, parking or {}, arm_length)
  w = lane_width
  half_in = {k: (spec[k].through + spec[k].left) * w + spec[k].shoulder
             for k in arms}
  half_out = {k: spec[k].out * w + spec[k].shoulder for k in arms}
  stop_dist = max(max(half_in.values()), max(half_out.values())) + 5.0
  book = LaneBook(speed_limit=speed_limit)
  chains = {}
  built = {k: _build_arm(rng, k, spec[k], w, half_in[k], half_out[k],
                         stop_dist, book, chains, side_streets, signalled)
           for k in arms}
  inbound = {k: built[k].inbound for k in arms}
  outbound = {k: built[k].outbound for k in arms}
  walk = {k: built[k].walk for k in arms}
  connectors = _connectors(arms, spec, inbound, outbound, half_in, half_out,
                           book, signalled=signalled, stop_arms=stop_arms,
                           stem=stem, speed_limit=speed_limit)
  stops = [p for k in arms for p in built[k].stops]
  lights, plan_info = [], None
  if signalled:
    lights, plan_info = _signals(rng, arms, inbound, walk, book, num_steps,
                                 signal_plan)
  else:
    stops += _stop_signs(arms, inbound, half_in, stop_dist, book,
                         stop_arms=stop_arms, stem=stem)
  area = close_corners(ops.unary_union(
      [s for k in arms for s in built[k].strips]))
  edges = road_edges(area, None, [c for k in arms for c in built[k].caps])
  anchors = anchors_lib.IntersectionAnchors(
      chains=chains,
      side_streets=tuple(st for k in arms for st in built[k].streets),
      arms=arms, spec=spec, inbound=inbound, outbound=outbound,
      connectors=connectors, stop_dist=stop_dist, walk=walk,
      signalled=signalled, stem=stem, plan=plan_info, half_in=half_in,
      half_out=half_out,
      parking=_parking(arms, spec, half_in, half_out, stop_dist))
  # Walkway lights are kept for the traffic model, but not written (WOMD
  # lights control lanes): `assemble` writes only the drive lanes' lights.
  return RoadMap(lanes=book.lanes,
                 lines=[l for k in arms for l in built[k].lines],
                 edges=edges,
                 crosswalks=[c for k in arms for c in built[k].crosswalks],
                 stop_signs=stops, lights=lights, area=area, anchors=anchors)


def _frame(k):
  """The unit vector along arm `k` (outwards) and its left normal."""
  ang = k * np.pi / 2
  u = np.array([libm.cos(ang), libm.sin(ang)])
  return u, np.array([-u[1], u[0]])


def _arm_specs(rng, arms, stem, left_lanes, n_in, n_out, parking,
               arm_length) -> dict:
  """arm -> `ArmSpec`, each field given or drawn.

  Each arm draws a left lane, its through lanes, lanes out and parking
  whether or not they are given (a fixed number of draws per arm, so that
  fixing one leaves the others' draws as they were).
  """
  spec = {}
  for k in arms:
    has_left = left_lanes.get(k, bool(rng.random() < 0.6))
    if stem is not None and k == stem:
      has_left = False
    through = n_in.get(k, int(rng.integers(1, 3)))
    outs = n_out.get(k, int(rng.integers(1, 3)))
    park = parking.get(k, bool(rng.random() < 0.6))
    shoulder = 2.6 if park else float(rng.uniform(0.3, 0.7))
    spec[k] = anchors_lib.ArmSpec(
        left=has_left, through=through, out=outs, park=park,
        shoulder=shoulder,
        length=arm_length or float(rng.uniform(130.0, 200.0)))
  return spec


def _build_arm(rng, k, sp: anchors_lib.ArmSpec, w, half_in, half_out,
               stop_dist, book: LaneBook, chains, side_streets,
               signalled) -> _Arm:
  """Arm `k`'s lanes (as a corridor running outwards from the junction:
  outbound lanes forward, right of it, inbound lanes backward), its side
  streets, lines, crosswalk and walkways. Adds its segments to `chains`."""
  u, n = _frame(k)
  length = sp.length
  d = np.arange(length, stop_dist - 1e-9, -SPACING)
  ref = d[::-1, None] * u
  num = len(ref)
  n_lanes_in = sp.through + sp.left
  in_offset = [np.full(num, w / 2 + j * w) for j in range(n_lanes_in)]
  out_offset = [np.full(num, -(w / 2 + j * w)) for j in range(sp.out)]
  right_edge = np.full(num, -half_out)
  left_edge = np.full(num, half_in)
  streets = []
  if side_streets:
    streets = side_lib.plan_side_streets(
        rng, num, sides=(-1, 1), blocked={},
        start_clearance=side_lib.ARM_SIDE_STREET_CLEARANCE)
  cuts_at = side_lib.side_street_cuts(streets, out_offset, in_offset,
                                      right_edge, left_edge, False, num)
  in_segs = [side_lib.segmented_lane(
      ref, o, side_lib.merge_cuts([0, num - 1], cuts_at.get(('bwd', j), {})),
      False, book.add, book.lanes) for j, o in enumerate(in_offset)]
  out_segs = [side_lib.segmented_lane(
      ref, o, side_lib.merge_cuts([0, num - 1], cuts_at.get(('fwd', j), {})),
      True, book.add, book.lanes) for j, o in enumerate(out_offset)]
  for segs in out_segs + in_segs:
    for _, _, lane_id in segs:
      chains[lane_id] = [l for _, _, l in segs]
  strips, caps, lines, stops, crosswalks = side_lib.build_side_streets(
      streets, ref, book.lanes, out_segs, in_segs, right_edge, left_edge,
      book.add, rng)
  strips.append(geometry.Polygon([
      -half_out * n, length * u - half_out * n,
      length * u + half_in * n, half_in * n]))
  caps.append((length * u - half_out * n, length * u + half_in * n))
  # Lines along the arm (outside the junction box).
  dd = np.arange(length, stop_dist - 1e-9, -SPACING)
  for j in range(1, n_lanes_in):
    kind = (MapType.ROAD_LINE_SOLID_SINGLE_WHITE if sp.left and j == 1
            else MapType.ROAD_LINE_BROKEN_SINGLE_WHITE)
    lines.append((kind, dd[:, None] * u + (j * w) * n))
  for j in range(1, sp.out):
    lines.append((MapType.ROAD_LINE_BROKEN_SINGLE_WHITE,
                  dd[::-1, None] * u - (j * w) * n))
  lines.append((MapType.ROAD_LINE_SOLID_DOUBLE_YELLOW,
                dd[::-1, None] * u + 0.0 * n))
  # Crosswalk across the arm just inside the stop line.
  c0, c1 = stop_dist - 4.5, stop_dist - 1.0
  crosswalks.append(np.array([
      c0 * u - half_out * n, c1 * u - half_out * n,
      c1 * u + half_in * n, c0 * u + half_in * n]))
  mid = (c0 + c1) / 2
  a = mid * u - (half_out + 2.0) * n
  b = mid * u + (half_in + 2.0) * n
  line = polyline.resample(np.stack([a, b]), SPACING)
  # With signals, pedestrians walking on their phase have right of way
  # over turning cars; at stop-controlled junctions they cross in gaps
  # (vehicles still never drive into a pedestrian on the crosswalk).
  walk_prio = 3 if signalled else 0
  walk = (book.add(line, kind='walk', priority=walk_prio, speed_limit=1.4,
                   in_map=False),
          book.add(line[::-1].copy(), kind='walk', priority=walk_prio,
                   speed_limit=1.4, in_map=False))
  return _Arm(inbound=[segs[-1][2] for segs in in_segs],
              outbound=[segs[0][2] for segs in out_segs], walk=walk,
              streets=streets, strips=strips, caps=caps, lines=lines,
              stops=stops, crosswalks=crosswalks)


def _connectors(arms, spec, inbound, outbound, half_in, half_out,
                book: LaneBook, *, signalled, stop_arms, stem,
                speed_limit) -> dict:
  """The turns through the junction: `(arm, turn, source lane)` ->
  connector lane id."""
  connectors = {}
  for k in arms:
    u, n = _frame(k)
    sp = spec[k]
    through_lanes = inbound[k][1:] if sp.left else inbound[k]
    moves = []
    right_arm, straight_arm, left_arm = (k + 1) % 4, (k + 2) % 4, (k + 3) % 4
    if left_arm in arms:
      moves.append(('left', inbound[k][0], outbound[left_arm][0], left_arm))
    if straight_arm in arms:
      for t, lane in enumerate(through_lanes):
        out = outbound[straight_arm][min(t, len(outbound[straight_arm]) - 1)]
        moves.append(('straight', lane, out, straight_arm))
    if right_arm in arms:
      moves.append(('right', inbound[k][-1], outbound[right_arm][-1],
                    right_arm))
    for turn, src, dst, arm in moves:
      p0, p1 = book.lanes[src].xy[-1], book.lanes[dst].xy[0]
      d0 = -u
      d1 = _frame(arm)[0]
      if turn == 'straight':
        # An S-curve where the exit lane is offset (an exit with fewer
        # lanes): a diagonal would cut the exit's kerb.
        xy = polyline.bezier(p0, d0, p1, d1)
      elif turn == 'right':
        # Concentric with the curb fillet (closing radius) of this corner,
        # so the turn keeps the lane's clearance from the curb: straight to
        # the fillet's tangent line, a quarter arc, straight again.
        o_in = float(np.dot(p0, n))
        o_out = float(np.dot(p1, u))
        q0 = (half_out[arm] + CURB_RADIUS) * u + o_in * n
        q1 = o_out * u + (half_in[k] + CURB_RADIUS) * n
        arc = polyline.bezier(q0, d0, q1, d1)
        xy = np.concatenate([
            polyline.resample(np.stack([p0, q0]), SPACING)[:-1], arc,
            polyline.resample(np.stack([q1, p1]), SPACING)[1:]])
      else:
        xy = polyline.bezier(p0, d0, p1, d1)
      prio = {'straight': 2, 'right': 2, 'left': 1}[turn]
      if stop_arms is not None and not signalled:
        prio = 0 if k in stop_arms else prio
      elif stem is not None:
        prio = 0 if k == stem else prio
      elif not signalled:
        prio = 1
      cid = book.add(xy, priority=prio, turn=turn, speed_limit=speed_limit)
      book.lanes[src].successors.append(cid)
      book.lanes[cid].successors.append(dst)
      connectors[(k, turn, src)] = cid
  return connectors


def _signal_plan(rng, num_steps, arms):
  """Two-phase signal plan over `num_steps` (0.1 s): arm -> states [steps]."""
  green = rng.uniform(9.0, 22.0, 2)
  yellow, all_red = 3.0, 1.0
  cycle = green.sum() + 2 * (yellow + all_red)
  offset = rng.uniform(0, cycle)
  t = (np.arange(num_steps) * 0.1 + offset) % cycle
  out = {}
  for arm in arms:
    group = arm % 2
    start = 0.0 if group == 0 else green[0] + yellow + all_red
    local = (t - start) % cycle
    st = np.full(num_steps, TrafficLightState.STOP, np.int32)
    st[local < green[group] + yellow] = TrafficLightState.CAUTION
    st[local < green[group]] = TrafficLightState.GO
    out[arm] = st
  return out, {'green': green, 'offset': offset, 'cycle': cycle}


def _signals(rng, arms, inbound, walk, book: LaneBook, num_steps,
             signal_plan):
  """`(lights, plan parameters)`: a light at the end of every inbound lane,
  then one per walkway (pedestrians cross arm k while the crossing
  traffic, arm k+1, has green)."""
  plan, plan_info = signal_plan or _signal_plan(rng, num_steps, arms)
  lights = []
  for k in arms:
    for lane_id in inbound[k]:
      book.lanes[lane_id].light = len(lights)
      lights.append(TrafficLight(lane_id, book.lanes[lane_id].xy[-1].copy(),
                                 plan[k].copy()))
  for k in arms:
    other = plan[(k + 1) % 4] if (k + 1) % 4 in plan else plan[(k + 3) % 4]
    for wid in walk[k]:
      book.lanes[wid].light = len(lights)
      lights.append(TrafficLight(wid, book.lanes[wid].xy[0].copy(),
                                 other.copy()))
  return lights, plan_info


def _stop_signs(arms, inbound, half_in, stop_dist, book: LaneBook, *,
                stop_arms, stem) -> list:
  """Stop signs at the end of the stopping arms' inbound lanes: every arm
  (all-way), the stem (T junction) or `stop_arms` (two-way)."""
  stops = []
  for k in arms:
    if stop_arms is not None and k not in stop_arms:
      continue
    if stop_arms is None and stem is not None and k != stem:
      continue
    u, n = _frame(k)
    for lane_id in inbound[k]:
      book.lanes[lane_id].stop_sign = True
    stops.append(stop_dist * u + (half_in[k] + 0.6) * n)
  return stops


def _parking(arms, spec, half_in, half_out, stop_dist) -> dict:
  """arm -> `ArmParking` along its shoulders, away from the junction."""
  out = {}
  for k in arms:
    u, n = _frame(k)
    if spec[k].park:
      out[k] = anchors_lib.ArmParking(
          u=u, n=n, inbound=half_in[k] - 1.3, outbound=-(half_out[k] - 1.3),
          start=stop_dist + 14.0, end=spec[k].length - 3.0)
  return out
