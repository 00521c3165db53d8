"""`corridor_map`: a multi-lane road with WOMD semantics.

Straight or curved (arcs of varying radius), optionally divided by a median
with a U-turn opening, optionally with a lane drop (merge), parking
shoulders, bike lanes, a mid-block crosswalk and side streets along its
kerbs. The steps below run in a fixed order: each draws from the generator
in turn, and lanes are numbered in the order they are added, so the order
is part of the output.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely
from shapely import geometry, ops

from cplanner_jax.data import libm
from cplanner_jax.data.datatypes import MapType
from cplanner_jax.scenarios import polyline
from cplanner_jax.scenarios.maps import anchors as anchors_lib
from cplanner_jax.scenarios.maps import side_streets as side_lib
from cplanner_jax.scenarios.maps.geometry import (SPACING, close_corners,
                                                   reference_line, road_edges,
                                                   runs, smoothstep, strip)
from cplanner_jax.scenarios.maps.road_map import LaneBook, RoadMap

# A mid-block crosswalk's width along the road (m).
CROSSWALK_WIDTH = 4.0
# A bike lane's width (m), between the outer lane and the kerb or the
# parking strip, and its cyclists' speed limit (m/s).
BIKE_LANE_WIDTH = 1.6
# A lane drop's taper length (m).
MERGE_TAPER = (50.0, 70.0)
BIKE_SPEED_LIMIT = 7.0


@dataclasses.dataclass
class _CrossSection:
  """A corridor's layout across its reference line `ref` [P, 2]: lateral
  offsets `[P]` of each lane and of the road edges, the shoulders (m, bike
  lanes included), and where its lane drop and U-turn opening lie.

  `lane_drop`: `(start, end)` reference indices of the taper, or None.
  `uturn`: `(station, (open from, open to), radius)`, or None.
  """

  ref: np.ndarray
  lane_width: float
  half_median: float
  fwd_offset: list
  bwd_offset: list
  right_edge: np.ndarray
  left_edge: np.ndarray
  shoulder: list
  bike: tuple
  bike_width: list
  lane_drop: tuple | None
  uturn: tuple | None

  @property
  def num(self) -> int:
    return len(self.ref)


def corridor_map(rng, *, length=320.0, curved=False, n_fwd=2, n_bwd=2,
                 lane_width=3.6, median_width=0.0, uturn=False, merge=False,
                 parking=(False, False), speed_limit=13.0, crosswalk=None,
                 bike=(False, False), freeway=False,
                 merge_length=MERGE_TAPER, side_streets=False) -> RoadMap:
  """A multi-lane road. See the module docstring.

  `bike`: a bike lane outside the outer forward (backward) lane, inside
  any parking strip (not with `merge`). `freeway`: its lanes are written
  as freeway lanes (WOMD type 1). `merge_length`: the lane drop's taper
  length range (m). `crosswalk`: a mid-block crosswalk at this fraction of
  the length, or None.

  Returns a `RoadMap` whose anchors are `CorridorAnchors`.
  Raises:
    ValueError: a bike lane along a lane drop, or a curved road that
      crosses itself (the generator resamples such a scene).
  """
  if merge and bike[0]:
    raise ValueError('corridor_map: a bike lane along a lane drop (merge) '
                     'is not modelled')
  xs = _cross_section(rng, length=length, curved=curved, n_fwd=n_fwd,
                      n_bwd=n_bwd, lane_width=lane_width,
                      median_width=median_width, uturn=uturn, merge=merge,
                      parking=parking, bike=bike, merge_length=merge_length)
  streets = (_plan_streets(rng, xs, crosswalk) if side_streets else [])
  book = LaneBook(freeway=freeway, speed_limit=speed_limit)
  fwd, bwd = _corridor_lanes(xs, book, streets)
  bike_lanes = _bike_lanes(xs, book)
  lane_drop = _wire_lane_drop(xs, book, fwd)
  opening = _uturn_lane(xs, book, fwd, bwd)
  (side_strips, side_caps, side_lines, side_stops,
   side_crosswalks) = side_lib.build_side_streets(
       streets, xs.ref, book.lanes, fwd, bwd, xs.right_edge, xs.left_edge,
       book.add, rng)
  area, medians = _drivable_area(xs, side_strips)
  edges = road_edges(area, medians, _end_caps(xs) + side_caps)
  lines = _painted_lines(rng, xs, streets, parking) + side_lines
  crosswalks, midblock = _midblock_crosswalk(xs, book, crosswalk)
  anchors = anchors_lib.CorridorAnchors(
      chains={l: [seg[2] for seg in segs] for segs in fwd + bwd
              for _, _, l in segs},
      side_streets=tuple(streets),
      corridor=anchors_lib.Corridor(xs.ref, fwd, bwd, xs.fwd_offset,
                                    xs.bwd_offset, xs.lane_width),
      bike_lanes=tuple(bike_lanes), lane_drop=lane_drop, uturn=opening,
      crosswalk=midblock, edge_offsets=(xs.right_edge, xs.left_edge),
      parking=((parking[0], xs.right_edge + 1.3),
               (parking[1], xs.left_edge - 1.3)))
  return RoadMap(lanes=book.lanes, lines=lines, edges=edges,
                 crosswalks=crosswalks + side_crosswalks,
                 stop_signs=side_stops, lights=[], area=area, anchors=anchors)


def _cross_section(rng, *, length, curved, n_fwd, n_bwd, lane_width,
                   median_width, uturn, merge, parking, bike,
                   merge_length) -> _CrossSection:
  """The reference line, the lanes' and edges' offsets, the lane drop's
  taper (the outermost forward lane blends into its neighbour) and the
  U-turn opening."""
  ref = reference_line(rng, length, curved)
  num = len(ref)
  w = lane_width
  m2 = median_width / 2 if n_bwd else 0.0
  shoulder = [2.6 if p else float(rng.uniform(0.3, 0.8)) for p in parking]
  bike = (bike[0], bike[1] and n_bwd > 0)
  bike_w = [BIKE_LANE_WIDTH if b else 0.0 for b in bike]
  shoulder = [s + b for s, b in zip(shoulder, bike_w)]
  n_f_total = n_fwd + (1 if merge else 0)
  station = np.arange(num)
  fwd_offset = [np.full(num, -(m2 + w / 2 + i * w)) for i in range(n_f_total)]
  bwd_offset = [np.full(num, m2 + w / 2 + i * w) for i in range(n_bwd)]
  right_edge = np.full(num, -(m2 + n_f_total * w + shoulder[0]))
  lane_drop = None
  if merge:
    i_ds = int(num * rng.uniform(0.45, 0.55))
    i_de = i_ds + int(rng.uniform(*merge_length) / SPACING)
    blend = smoothstep((station - i_ds) / (i_de - i_ds))
    fwd_offset[-1] = fwd_offset[-1] + blend * w
    right_edge = right_edge + blend * w
    lane_drop = (i_ds, i_de)
  opening = None
  if uturn:
    i_u = int(num * rng.uniform(0.5, 0.6))
    radius = (median_width + 2 * w) / 2
    open0 = i_u - int(4.0 / SPACING)
    open1 = i_u + int((radius + 9.0) / SPACING)
    opening = (i_u, (open0, open1), radius)
  left_edge = np.full(num, m2 + n_bwd * w + shoulder[1]) if n_bwd else np.full(
      num, shoulder[1])
  return _CrossSection(ref, w, m2, fwd_offset, bwd_offset, right_edge,
                       left_edge, shoulder, bike, bike_w, lane_drop, opening)


def _plan_streets(rng, xs: _CrossSection, crosswalk) -> list:
  """Side streets along the kerbs, clear of the corridor's own features.

  No right-side street along a lane drop's lanes (the kerb lane changes at
  the taper); one-way corridors have no left kerb lanes.
  """
  clear = int(side_lib.SIDE_STREET_CLEARANCE / SPACING)
  blocked = []
  if xs.lane_drop is not None:
    blocked.append(xs.lane_drop)
  if xs.uturn is not None:
    blocked.append(xs.uturn[1])
  if crosswalk is not None:
    blocked.append((int(xs.num * crosswalk),) * 2)
  blocked = [(a - clear, b + clear) for a, b in blocked]
  sides = ([] if xs.lane_drop is not None else [-1]) + (
      [1] if xs.bwd_offset else [])
  return side_lib.plan_side_streets(rng, xs.num, sides=sides,
                                    blocked={-1: blocked, 1: blocked})


def _corridor_lanes(xs: _CrossSection, book: LaneBook, streets):
  """The forward and backward lanes, each split into segments where other
  lanes join or leave it (a lane drop, a U-turn, side streets' turns).

  Returns `(fwd, bwd)`: per lane, its `(i0, i1, lane_id)` segments.
  """
  num = xs.num
  n_f_total, n_bwd = len(xs.fwd_offset), len(xs.bwd_offset)
  # Left turns into side streets cross an undivided road only.
  left_turns = n_bwd > 0 and xs.half_median == 0
  uncut = [('fwd', n_f_total - 1)] if xs.lane_drop is not None else []
  cuts_at = side_lib.side_street_cuts(streets, xs.fwd_offset, xs.bwd_offset,
                                      xs.right_edge, xs.left_edge, left_turns,
                                      num, uncut=uncut)
  fwd, bwd = [], []
  for i in range(n_f_total):
    cuts = [0, num - 1]
    if xs.lane_drop is not None and i == n_f_total - 2:
      cuts.append(xs.lane_drop[1])
    if xs.lane_drop is not None and i == n_f_total - 1:
      cuts = [0, xs.lane_drop[1]]
    if xs.uturn is not None and i == 0:
      cuts.append(xs.uturn[0])
    fwd.append(side_lib.segmented_lane(
        xs.ref, xs.fwd_offset[i],
        side_lib.merge_cuts(cuts, cuts_at.get(('fwd', i), {})), True,
        book.add, book.lanes))
  for i in range(n_bwd):
    cuts = [0, num - 1]
    if xs.uturn is not None and i == n_bwd - 1:
      cuts.append(xs.uturn[0])
    bwd.append(side_lib.segmented_lane(
        xs.ref, xs.bwd_offset[i],
        side_lib.merge_cuts(cuts, cuts_at.get(('bwd', i), {})), False,
        book.add, book.lanes))
  return fwd, bwd


def _bike_lanes(xs: _CrossSection, book: LaneBook) -> list:
  """The bike lanes' ids: outside the outer lane of each direction."""
  m2, w = xs.half_median, xs.lane_width
  n_f_total, n_bwd = len(xs.fwd_offset), len(xs.bwd_offset)
  bike_lanes = []
  if xs.bike[0]:
    xy = polyline.offset(xs.ref, -(m2 + n_f_total * w + xs.bike_width[0] / 2))
    bike_lanes.append(book.add(xy, kind='bike', freeway=False,
                               speed_limit=BIKE_SPEED_LIMIT))
  if xs.bike[1]:
    xy = polyline.offset(xs.ref, m2 + n_bwd * w +
                         xs.bike_width[1] / 2)[::-1].copy()
    bike_lanes.append(book.add(xy, kind='bike', freeway=False,
                               speed_limit=BIKE_SPEED_LIMIT))
  return bike_lanes


def _wire_lane_drop(xs: _CrossSection, book: LaneBook,
                    fwd) -> anchors_lib.LaneDrop | None:
  """The dropped lane yields to (and continues as) the lane beside it."""
  if xs.lane_drop is None:
    return None
  start, end = xs.lane_drop
  drop = fwd[-1][0][2]
  book.lanes[drop].priority = 0
  target = [seg for seg in fwd[-2] if seg[0] == end][0][2]
  book.lanes[drop].successors.append(target)
  return anchors_lib.LaneDrop(start=start, end=end, drop_lane=drop,
                              target_lane=target)


def _uturn_lane(xs: _CrossSection, book: LaneBook, fwd,
                bwd) -> anchors_lib.UTurnOpening | None:
  """A half-circle connector through the median opening, from the inner
  forward lane to the outer backward lane."""
  if xs.uturn is None:
    return None
  i_u, opening, radius = xs.uturn
  start = polyline.offset(xs.ref, xs.fwd_offset[0])[i_u]
  end = polyline.offset(xs.ref, xs.bwd_offset[-1])[i_u]
  h = polyline.headings(xs.ref)[i_u]
  centre = (start + end) / 2
  r = np.linalg.norm(end - start) / 2
  ang = np.linspace(0.0, np.pi, max(int(np.pi * r / SPACING), 8))
  # Left turn around `centre`: start is at angle h - pi/2 from it.
  phi = h - np.pi / 2 + ang
  arc = centre + r * np.stack([libm.cos(phi), libm.sin(phi)], -1)
  uturn_id = book.add(arc, priority=0, turn='uturn', in_map=True)
  inner = [seg for seg in fwd[0] if seg[1] == i_u][0][2]
  outer_after = [seg for seg in bwd[-1] if seg[1] == i_u][0][2]
  book.lanes[inner].successors.append(uturn_id)
  book.lanes[uturn_id].successors.append(outer_after)
  return anchors_lib.UTurnOpening(station=i_u, opening=opening, radius=radius,
                                  lane=uturn_id, from_lane=inner,
                                  to_lane=outer_after)


def _drivable_area(xs: _CrossSection, side_strips):
  """`(area, medians)`: the drivable area without the medians, and the
  median islands. Side streets get kerb fillets (closed before the medians
  are cut out, so that closing cannot fill them)."""
  num = xs.num
  area = strip(xs.ref, xs.left_edge, xs.right_edge)
  if not area.is_valid:
    # The 0.6 pi cap in `reference_line` bounds only the total turn: an arc
    # can still loop (e.g. -270 deg then +155 deg) and lay the road across
    # itself, where no junction is modelled and GEOS cannot union the side
    # streets with it. Refused (the generator resamples) rather than
    # repaired, so that every road that does not cross itself is unchanged.
    raise ValueError('corridor_map: the road crosses itself; '
                     f'{shapely.is_valid_reason(area)}')
  if side_strips:
    area = close_corners(ops.unary_union([area, *side_strips]))
  medians = geometry.Polygon()
  m2 = xs.half_median
  if m2 > 0:
    pieces = []
    spans = [(0, num - 1)]
    if xs.uturn is not None:
      o0, o1 = xs.uturn[1]
      spans = [(0, o0), (o1, num - 1)]
    for a, b in spans:
      seg = xs.ref[a:b + 1]
      pieces.append(strip(seg, np.full(len(seg), m2), np.full(len(seg), -m2)))
    medians = ops.unary_union(pieces)
    area = area.difference(medians)
  return area, medians


def _end_caps(xs: _CrossSection) -> list:
  """The segments across the road's two ends, where it leaves the map."""
  ref, right, left = xs.ref, xs.right_edge, xs.left_edge
  return [(polyline.offset(ref[:2], [right[0]] * 2)[0],
           polyline.offset(ref[:2], [left[0]] * 2)[0]),
          (polyline.offset(ref[-2:], [right[-1]] * 2)[-1],
           polyline.offset(ref[-2:], [left[-1]] * 2)[-1])]


def _painted_lines(rng, xs: _CrossSection, streets, parking) -> list:
  """Broken white between same-direction lanes, a yellow centre line
  between directions when there is no median, solid white at shoulders
  (broken where a side street or driveway opens the kerb)."""
  ref, num, w = xs.ref, xs.num, xs.lane_width
  n_bwd = len(xs.bwd_offset)
  lines = []
  for group in (xs.fwd_offset, xs.bwd_offset):
    for i in range(len(group) - 1):
      off = (group[i] + group[i + 1]) / 2
      stop = num
      if (xs.lane_drop is not None and group is xs.fwd_offset and
          i == len(group) - 2):
        stop = xs.lane_drop[0]
      lines.append((MapType.ROAD_LINE_BROKEN_SINGLE_WHITE,
                    polyline.offset(ref[:stop], off[:stop])))
  if n_bwd and xs.half_median == 0:
    centre = (MapType.ROAD_LINE_SOLID_DOUBLE_YELLOW,
              MapType.ROAD_LINE_SOLID_DOUBLE_YELLOW,
              MapType.ROAD_LINE_BROKEN_SINGLE_YELLOW,
              MapType.ROAD_LINE_PASSING_DOUBLE_YELLOW)[int(rng.integers(4))]
    lines.append((centre, ref.copy()))
  for side, lanes_off in ((0, xs.fwd_offset[-1]),
                          (1, xs.bwd_offset[-1] if n_bwd else None)):
    if lanes_off is None or xs.shoulder[side] < 1.0:
      continue
    sign = -1 if side == 0 else 1
    keep = ~side_lib.open_kerb(streets, sign, num)
    kerb_lines = [polyline.offset(ref, lanes_off + sign * w / 2)]
    if xs.bike[side] and parking[side]:
      kerb_lines.append(polyline.offset(ref, lanes_off + sign * (
          w / 2 + xs.bike_width[side])))
    for xy in kerb_lines:
      lines += [(MapType.ROAD_LINE_SOLID_SINGLE_WHITE, piece)
                for piece in runs(xy, keep)]
  return lines


def _midblock_crosswalk(xs: _CrossSection, book: LaneBook, crosswalk):
  """`(crosswalk polygons, MidBlockCrosswalk or None)`: a zebra crossing
  at the fraction `crosswalk` of the length, with walkways from kerb to
  kerb, a pace beyond each (unsignalled: walkers have right of way once on
  it)."""
  if crosswalk is None:
    return [], None
  i_c = int(xs.num * crosswalk)
  head = polyline.headings(xs.ref)[i_c]
  u = np.array([libm.cos(head), libm.sin(head)])
  n = np.array([-u[1], u[0]])
  lo, hi = xs.right_edge[i_c], xs.left_edge[i_c]
  half = CROSSWALK_WIDTH / 2
  centre = xs.ref[i_c]
  polygon = np.array([centre - half * u + lo * n, centre + half * u + lo * n,
                      centre + half * u + hi * n, centre - half * u + hi * n])
  line = polyline.resample(np.stack([centre + (lo - 1.0) * n,
                                     centre + (hi + 1.0) * n]), SPACING)
  walks = tuple(book.add(xy, kind='walk', priority=3, in_map=False,
                         speed_limit=1.4)
                for xy in (line, line[::-1].copy()))
  return [polygon], anchors_lib.MidBlockCrosswalk(station=i_c, walk=walks)
