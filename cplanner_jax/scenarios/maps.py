"""Procedural road maps with WOMD semantics (host NumPy + shapely).

Every map is built in a canonical frame from a `np.random.Generator`:
  * `corridor_map`: a multi-lane road, straight or curved (arcs of varying
    radius), optionally divided by a median with a U-turn opening, optionally
    with a lane drop (merge) and parking shoulders.
  * `intersection_map`: a 4-way or T junction of straight arms, with
    dedicated left-turn lanes, crosswalks, and either traffic lights (phases
    over the whole log) or stop signs.

Road edges are the boundary of the drivable area (union of all road strips,
closed morphologically so that junction corners get curb fillets), oriented
so that the road lies to the LEFT of each edge's direction (exterior rings
counter-clockwise, median holes clockwise): the sign convention of the
off-road metric. Boundary pieces where a road leaves the map are dropped.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import shapely
from shapely import affinity, geometry, ops

from cplanner_jax.data.datatypes import MapType, TrafficLightState
from cplanner_jax.scenarios import lane_graph, polyline

_SPACING = 0.5
# Closing radius for curb fillets at junction corners.
_CURB_RADIUS = 5.0


@dataclasses.dataclass
class TrafficLight:
  """One signal head: controls the lane `lane_id` at its stop point `xy`."""

  lane_id: int
  xy: np.ndarray
  states: np.ndarray  # [num_sim_steps] int, starting at the first sim step


@dataclasses.dataclass
class RoadMap:
  """A generated map. Lanes of kind 'walk' are pedestrian paths (not drawn).

  Attributes:
    lanes: id -> Lane.
    lines: list of `(MapType, [P, 2])` painted road lines.
    edges: list of `(MapType, [P, 2])` road edges (15 boundary, 16 median).
    crosswalks: list of `[P, 2]` closed polygons (type 18).
    stop_signs: list of `[2]` positions (type 17).
    lights: traffic lights (at most 16).
    area: shapely drivable area (canonical frame until `transform`).
    info: template anchors used by the scenario families.
    routes: cache of lane-sequence routes (`agents.lane_route`), canonical
      frame only (not carried over by `transform`).
  """

  lanes: dict
  lines: list
  edges: list
  crosswalks: list
  stop_signs: list
  lights: list
  area: object
  info: dict
  conflicts: list = dataclasses.field(default_factory=list)
  routes: dict = dataclasses.field(default_factory=dict, repr=False)

  def transform(self, yaw: float, shift) -> 'RoadMap':
    """Rotates by `yaw` about the origin, then translates by `shift`."""
    c, s = np.cos(yaw), np.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    shift = np.asarray(shift, np.float64)
    f = lambda xy: np.asarray(xy) @ rot.T + shift
    lanes = {}
    for k, lane in self.lanes.items():
      lanes[k] = dataclasses.replace(lane, xy=f(lane.xy))
    lights = [dataclasses.replace(l, xy=f(l.xy)) for l in self.lights]
    area = affinity.translate(
        affinity.rotate(self.area, yaw, origin=(0, 0), use_radians=True),
        *shift)
    info = dict(self.info)
    info['frame'] = (yaw, shift)
    return RoadMap(lanes=lanes, lines=[(t, f(p)) for t, p in self.lines],
                   edges=[(t, f(p)) for t, p in self.edges],
                   crosswalks=[f(p) for p in self.crosswalks],
                   stop_signs=[f(p) for p in self.stop_signs], lights=lights,
                   area=area, info=info, conflicts=self.conflicts)


class _Ids:
  def __init__(self):
    self.next = 1

  def __call__(self):
    self.next += 1
    return self.next - 1


def _smoothstep(u):
  u = np.clip(u, 0.0, 1.0)
  return u * u * (3 - 2 * u)


def _strip(ref, left, right):
  """Polygon between lateral offsets `right < left` (`[P]` or scalars)."""
  lft = polyline.offset(ref, left)
  rgt = polyline.offset(ref, right)
  return geometry.Polygon(np.concatenate([rgt, lft[::-1]]))


def _edges(area, medians, caps):
  """Oriented road-edge polylines from the drivable area.

  Args:
    area: shapely (Multi)Polygon, already without medians.
    medians: shapely geometry of median islands (for typing 16 vs 15).
    caps: list of `(a, b)` segments where roads leave the map.
  """
  area = shapely.make_valid(area)
  polys = [area] if area.geom_type == 'Polygon' else [
      g for g in getattr(area, 'geoms', []) if g.geom_type == 'Polygon']
  cap_lines = geometry.MultiLineString([list(c) for c in caps]) if caps else None
  if cap_lines is not None:
    shapely.prepare(cap_lines)
  if medians is not None and not medians.is_empty:
    shapely.prepare(medians)
  out = []
  for poly in polys:
    poly = shapely.geometry.polygon.orient(poly, sign=1.0)
    for ring in [poly.exterior, *poly.interiors]:
      xy = np.asarray(ring.coords)[:-1]
      if cap_lines is not None:
        on_cap = shapely.dwithin(shapely.points(xy), cap_lines, 0.05)
      else:
        on_cap = np.zeros(len(xy), bool)
      # Segment k runs xy[k] -> xy[k+1]; drop those lying on a cap.
      nxt = np.roll(on_cap, -1)
      keep_seg = ~(on_cap & nxt)
      if keep_seg.all():
        pieces = [np.concatenate([xy, xy[:1]])]
      else:
        start = int(np.argmin(keep_seg))  # a dropped segment
        order = (np.arange(len(xy)) + start + 1) % len(xy)
        pieces, cur = [], []
        for k in order:
          if keep_seg[k]:
            if not cur:
              cur.append(xy[k])
            cur.append(xy[(k + 1) % len(xy)])
          elif cur:
            pieces.append(np.asarray(cur))
            cur = []
        if cur:
          pieces.append(np.asarray(cur))
      for piece in pieces:
        if len(piece) < 2 or polyline.arc_length(piece)[-1] < 1.0:
          continue
        piece = polyline.resample(piece, _SPACING)
        if medians is not None and not medians.is_empty:
          near = shapely.dwithin(shapely.points(piece), medians, 0.1)
          # Split into runs by type so each polyline has one type.
          kinds = np.where(near, MapType.ROAD_EDGE_MEDIAN,
                           MapType.ROAD_EDGE_BOUNDARY)
          cuts = np.nonzero(np.diff(kinds))[0] + 1
          for run, kind in zip(np.split(piece, cuts), np.split(kinds, cuts)):
            if len(run) >= 2:
              out.append((int(kind[0]), run))
        else:
          out.append((MapType.ROAD_EDGE_BOUNDARY, piece))
  return out


def _close(area):
  return area.buffer(_CURB_RADIUS, quad_segs=6).buffer(-_CURB_RADIUS,
                                                       quad_segs=6)


def _reference_line(rng, length, curved):
  """A road reference line: straight, or arcs and straights (radius 35-400 m)."""
  if not curved:
    return polyline.from_curvature([0.0, 0.0], 0.0, [length], [0.0])
  num = int(rng.integers(2, 4))
  cuts = np.sort(rng.uniform(0.15, 0.85, num - 1)) * length
  lengths = np.diff(np.concatenate([[0.0], cuts, [length]]))
  ks = []
  for _ in range(num):
    if rng.random() < 0.3:
      ks.append(0.0)
    else:
      ks.append(rng.choice([-1, 1]) / rng.uniform(35.0, 400.0))
  # Keep the total turn moderate so the road stays inside a compact area.
  total = float(np.dot(lengths, ks))
  if abs(total) > np.pi * 0.6:
    ks = list(np.asarray(ks) * (np.pi * 0.6 / abs(total)))
  start = -length / 2.0
  ref = polyline.from_curvature([0.0, 0.0], 0.0, lengths, ks)
  return ref - ref[len(ref) // 2] + [0.0, 0.0] if start else ref


@dataclasses.dataclass
class Corridor:
  """Lanes of a corridor, indexed by reference-line station.

  `fwd[i]` is the i-th forward lane (0 = next to the centre) as a list of
  `(i0, i1, lane_id)` segments over reference indices; `fwd_offset[i]` its
  lateral offset `[P]`. `bwd` likewise for the opposite direction, whose
  lane xy run from high to low station.
  """

  ref: np.ndarray
  fwd: list
  bwd: list
  fwd_offset: list
  bwd_offset: list
  lane_width: float


# A mid-block crosswalk's width along the road (m).
CROSSWALK_WIDTH = 4.0
# A bike lane's width (m), between the outer lane and the kerb or the
# parking strip, and its cyclists' speed limit (m/s).
BIKE_LANE_WIDTH = 1.6
# A lane drop's taper length (m).
MERGE_TAPER = (50.0, 70.0)
BIKE_SPEED_LIMIT = 7.0


# Side streets (T junctions, stop-controlled) and driveways along a
# corridor's kerbs, so that the corridor is a street in a network rather
# than a lone road: junction spacing along a kerb (m, city blocks), the side
# street's reach out of the map (m), its lane width (m) and speed limit
# (m/s), and how far its stop line sits back from the corridor's kerb (m;
# room for a crosswalk in front of it).
SIDE_STREET_SPACING = (45.0, 90.0)
SIDE_STREET_LENGTH = (35.0, 60.0)
SIDE_STREET_LANE_WIDTH = (3.0, 3.4)
SIDE_STREET_SPEED = (7.0, 10.0)
SIDE_STREET_SETBACK = 6.0
SIDE_STREET_CROSSWALK_SHARE = 0.5
# Side streets with a parking strip (m wide) along both kerbs.
SIDE_STREET_PARKING_SHARE = 0.5
SIDE_STREET_PARKING_WIDTH = 2.4
# Driveways between junctions: how many per block, their width and depth (m).
DRIVEWAYS_PER_BLOCK = (0, 3)
DRIVEWAY_WIDTH = (3.5, 5.0)
DRIVEWAY_DEPTH = (5.0, 8.0)
# A random route turns off into a side street with this weight against 1
# for going on (most traffic stays on the main road).
SIDE_TURN_WEIGHT = 0.2
# No junction or driveway this close to a corridor's ends, or to its own
# features (m): lane-drop tapers, U-turn openings, mid-block crosswalks.
SIDE_STREET_CLEARANCE = 30.0
# On a junction's arm, from the arm's stop line (m): half a block.
ARM_SIDE_STREET_CLEARANCE = 20.0


@dataclasses.dataclass
class SideStreet:
  """A junction (or driveway) on one kerb of a corridor.

  `station`: reference index of its centre line; `side`: -1 right kerb
  (forward lanes' side), +1 left; `width` across it (m); `depth` out of the
  map (m). Streets also have `lane_width`, `crosswalk` and `parking`
  (a strip along both kerbs) and, once built, `inbound` and `outbound`
  lane ids, `centre_line` (`[P, 2]`, from the stop line outwards) and
  `mouth` (a shapely polygon over the opening).
  """

  station: int
  side: int
  kind: str  # 'street' or 'driveway'
  width: float
  depth: float
  lane_width: float = 0.0
  crosswalk: bool = False
  parking: bool = False
  inbound: int = -1
  outbound: int = -1
  mouth: object = None
  centre_line: object = None


def _plan_side_streets(rng, num, *, sides, blocked,
                       start_clearance=SIDE_STREET_CLEARANCE):
  """Side streets and driveways along the kerbs `sides` (-1, +1), clear of
  the reference-index ranges `blocked` ({side: [(i0, i1)]}), at least
  `start_clearance` (m) from the start and `SIDE_STREET_CLEARANCE` from
  the end. Left and right junctions never face each other (T junctions
  only)."""
  clear = int(SIDE_STREET_CLEARANCE / _SPACING)
  start = int(start_clearance / _SPACING)
  out = []
  for side in sides:
    spans = blocked.get(side, []) + [(0, start), (num - 1 - clear, num - 1)]
    free = lambda i, half: all(i + half < a or i - half > b
                               for a, b in spans)
    s = float(rng.uniform(10.0, SIDE_STREET_SPACING[1]))
    prev_end = 0.0
    while s / _SPACING < num:
      lane_w = float(rng.uniform(*SIDE_STREET_LANE_WIDTH))
      parking = bool(rng.random() < SIDE_STREET_PARKING_SHARE)
      street = SideStreet(
          int(s / _SPACING), side, 'street',
          2 * (lane_w + parking * SIDE_STREET_PARKING_WIDTH),
          float(rng.uniform(*SIDE_STREET_LENGTH)), lane_width=lane_w,
          crosswalk=bool(rng.random() < SIDE_STREET_CROSSWALK_SHARE),
          parking=parking)
      half = int((street.width / 2 + 20.0) / _SPACING)
      facing = any(o.kind == 'street' and o.side != side and
                   abs(o.station - street.station) < half for o in out)
      if free(street.station, half) and not facing:
        out.append(street)
        end = s - street.width / 2 - 8.0
      else:
        end = s
      # Driveways over the block before this junction.
      for _ in range(int(rng.integers(*DRIVEWAYS_PER_BLOCK))):
        at = float(rng.uniform(prev_end + 8.0, max(end, prev_end + 8.0)))
        drive = SideStreet(int(at / _SPACING), side, 'driveway',
                           float(rng.uniform(*DRIVEWAY_WIDTH)),
                           float(rng.uniform(*DRIVEWAY_DEPTH)))
        dhalf = int((drive.width / 2 + 4.0) / _SPACING)
        if free(drive.station, dhalf) and all(
            abs(o.station - drive.station) * _SPACING >
            (o.width + drive.width) / 2 + 6.0 for o in out if o.side == side):
          out.append(drive)
      prev_end = s + street.width / 2 + 8.0
      s += float(rng.uniform(*SIDE_STREET_SPACING))
  return sorted(out, key=lambda o: (o.side, o.station))


def _near_far(street, n_fwd_total, n_bwd):
  """The lane keys of the kerb lane beside `street` (whose traffic passes
  it on its right) and of the opposite direction's inner lane."""
  if street.side < 0:
    return ('fwd', n_fwd_total - 1), ('bwd', 0) if n_bwd else None
  return ('bwd', n_bwd - 1), ('fwd', 0)


def _side_street_cuts(streets, fwd_offset, bwd_offset, right_edge, left_edge,
                      left_turns, num, uncut=()):
  """Where the corridor's lanes split for `streets`' turns.

  A junction's turns leave and join the corridor's lanes at lane ends, so
  the kerb lane (and, with `left_turns`, the opposite inner lane) splits at
  each turn's end ('attach'); every other lane splits at the junction's
  centre line ('centre', as WOMD's lane segments end at junctions). Sets
  each street's `attach` {name: reference index}. Lanes in `uncut` (a lane
  drop, which families drive as one lane) get no centre cuts.

  Returns {lane key: {'attach': [indices], 'centre': [indices]}}.
  """
  out = {}
  offsets = {'fwd': fwd_offset, 'bwd': bwd_offset}
  for st in streets:
    if st.kind != 'street':
      continue
    i = st.station
    kerb = (right_edge if st.side < 0 else left_edge)[i]
    near, far = _near_far(st, len(fwd_offset), len(bwd_offset))
    # Along-road metres (along the kerb lane's travel) to reference index.
    index = lambda a: int(np.clip(i + round(-st.side * a / _SPACING), 1,
                                  num - 2))
    half = st.lane_width / 2
    # Right turns leave and join the kerb lane where the kerb's fillet
    # begins (`_build_side_streets` rounds them with it).
    st.attach = {'near_div': index(-st.width / 2 - _CURB_RADIUS),
                 'near_merge': index(st.width / 2 + _CURB_RADIUS)}
    out.setdefault(near, {'attach': [], 'centre': []})['attach'] += [
        st.attach['near_div'], st.attach['near_merge']]
    if left_turns and far is not None:
      reach = 0.7 * (abs(kerb - offsets[far[0]][far[1]][i]) +
                     SIDE_STREET_SETBACK)
      st.attach.update(far_div=index(-half + reach),
                       far_merge=index(half - reach))
      out.setdefault(far, {'attach': [], 'centre': []})['attach'] += [
          st.attach['far_div'], st.attach['far_merge']]
    # Not the lanes a turn joins: a turn converging on a lane must meet one
    # segment, or the part before the cut would read as a crossing.
    joined = {near, far} if 'far_div' in st.attach else {near}
    for key in [('fwd', k) for k in range(len(fwd_offset))] + [
        ('bwd', k) for k in range(len(bwd_offset))]:
      if key in uncut or key in joined:
        continue
      out.setdefault(key, {'attach': [], 'centre': []})['centre'].append(i)
  return out


def _merge_cuts(cuts, extra, min_gap=4):
  """`cuts` (reference indices) with a lane's side-street cuts: turn ends
  always, junction centres only where no other cut is within `min_gap`."""
  cuts = set(cuts) | set(extra.get('attach', []))
  for c in extra.get('centre', []):
    if all(abs(c - o) >= min_gap for o in cuts):
      cuts.add(c)
  return sorted(cuts)


def _segmented_lane(ref, offset, cuts, forward, add_lane, lanes):
  """One lane along `ref` at lateral `offset`, split at the reference
  indices `cuts` (sorted, both ends included) into segments that succeed
  each other. Forward lanes run along `ref`, others against it.

  Returns `[(low index, high index, lane id)]` in driving order.
  """
  xy = polyline.offset(ref, offset)
  pieces = list(zip(cuts[:-1], cuts[1:]))
  if not forward:
    pieces = pieces[::-1]
  segs = []
  for a, b in pieces:
    piece = xy[a:b + 1] if forward else xy[a:b + 1][::-1].copy()
    segs.append((a, b, add_lane(piece)))
  for (_, _, l0), (_, _, l1) in zip(segs[:-1], segs[1:]):
    lanes[l0].successors.append(l1)
  return segs


def _unit(v):
  v = np.asarray(v, np.float64)
  return v / np.linalg.norm(v)


def _build_side_streets(streets, ref, lanes, fwd, bwd, right_edge, left_edge,
                        add_lane, rng):
  """Lanes, turns, stop signs, crosswalks and drivable strips of `streets`.

  Returns (strips, caps, lines, stop_signs, crosswalks).
  """
  heads = polyline.headings(ref)
  groups = {'fwd': fwd, 'bwd': bwd}

  def seg(key, index, ending):
    # The segment of lane `key` that ends (or starts) at `index`, in
    # driving order (backward lanes run from high to low index).
    forward = key[0] == 'fwd'
    for lo, hi, lane_id in groups[key[0]][key[1]]:
      if ending and (hi if forward else lo) == index:
        return lane_id
      if not ending and (lo if forward else hi) == index:
        return lane_id
    raise ValueError(f'no segment of {key} {"ends" if ending else "starts"} '
                     f'at reference index {index}')

  def direction(lane_id, at_end):
    xy = lanes[lane_id].xy
    return _unit(xy[-1] - xy[-2]) if at_end else _unit(xy[1] - xy[0])

  strips, caps, lines, stops, crosswalks = [], [], [], [], []
  for st in streets:
    i = st.station
    h = heads[i]
    u = np.array([np.cos(h), np.sin(h)])
    n = np.array([-u[1], u[0]])
    kerb = (right_edge if st.side < 0 else left_edge)[i]
    out_dir = st.side * n  # away from the corridor
    along = -st.side * u  # the kerb lane's travel direction
    mouth = ref[i] + kerb * n
    half = st.width / 2
    end = mouth + st.depth * out_dir
    strips.append(geometry.Polygon([
        mouth - out_dir - half * along, end - half * along,
        end + half * along, mouth - out_dir + half * along]))
    caps.append((end - half * along, end + half * along))
    st.mouth = geometry.Polygon([
        mouth - 3.0 * out_dir - (half + 1.0) * along,
        mouth + 2.0 * out_dir - (half + 1.0) * along,
        mouth + 2.0 * out_dir + (half + 1.0) * along,
        mouth - 3.0 * out_dir + (half + 1.0) * along])
    if st.kind != 'street':
      continue
    speed = float(rng.uniform(*SIDE_STREET_SPEED))
    lw = st.lane_width
    start = mouth + SIDE_STREET_SETBACK * out_dir
    # Driving on the right: leaving the corridor on the upstream half,
    # arriving on the downstream half.
    leave = polyline.resample(np.stack([start - lw / 2 * along,
                                        end - lw / 2 * along]), _SPACING)
    arrive = polyline.resample(np.stack([end + lw / 2 * along,
                                         start + lw / 2 * along]), _SPACING)
    st.outbound = add_lane(leave, speed_limit=speed, freeway=False)
    st.inbound = add_lane(arrive, speed_limit=speed, freeway=False,
                          stop_sign=True)
    near, far = _near_far(st, len(fwd), len(bwd))
    turns = [('right', seg(near, st.attach['near_div'], True), st.outbound,
              2),
             ('right', st.inbound, seg(near, st.attach['near_merge'], False),
              0)]
    if 'far_div' in st.attach:
      turns += [('left', seg(far, st.attach['far_div'], True), st.outbound,
                 1),
                ('left', st.inbound, seg(far, st.attach['far_merge'], False),
                 0)]
    for turn, src, dst, prio in turns:
      p0, d0 = lanes[src].xy[-1], direction(src, True)
      p1, d1 = lanes[dst].xy[0], direction(dst, False)
      if turn == 'right':
        # Round the corner with the kerb's fillet: the side-street end of
        # the turn runs straight between the stop line and the fillet.
        corner = mouth + _CURB_RADIUS * out_dir
        if src == st.inbound:
          q = p0 + np.dot(corner - p0, d0) * d0
          xy = np.concatenate([polyline.resample(np.stack([p0, q]),
                                                 _SPACING)[:-1],
                               polyline.bezier(q, d0, p1, d1)])
        else:
          q = p1 - np.dot(p1 - corner, d1) * d1
          xy = np.concatenate([polyline.bezier(p0, d0, q, d1),
                               polyline.resample(np.stack([q, p1]),
                                                 _SPACING)[1:]])
      else:
        xy = polyline.bezier(p0, d0, p1, d1)
      cid = add_lane(xy, priority=prio, turn=turn, speed_limit=speed,
                     freeway=False, route_weight=SIDE_TURN_WEIGHT)
      lanes[src].successors.append(cid)
      lanes[cid].successors.append(dst)
    st.centre_line = polyline.resample(np.stack([start, end]), _SPACING)
    lines.append((MapType.ROAD_LINE_SOLID_DOUBLE_YELLOW, st.centre_line))
    stops.append(start + (half + 0.6) * along)
    if st.crosswalk:
      c0, c1 = 1.0, SIDE_STREET_SETBACK - 1.5
      crosswalks.append(np.array([
          mouth + c0 * out_dir - half * along,
          mouth + c1 * out_dir - half * along,
          mouth + c1 * out_dir + half * along,
          mouth + c0 * out_dir + half * along]))
  return strips, caps, lines, stops, crosswalks


def _open_kerb(streets, side, num):
  """`[num]` bool: reference indices where `side`'s kerb opens onto a side
  street or driveway (painted kerb lines break there)."""
  mask = np.zeros(num, bool)
  for st in streets:
    if st.side == side:
      half = int((st.width / 2 + 2.0) / _SPACING)
      mask[max(st.station - half, 0):st.station + half + 1] = True
  return mask


def _runs(xy, keep):
  """The pieces of polyline `xy` [P, 2] where `keep` [P] holds."""
  cuts = np.nonzero(np.diff(keep.astype(np.int8)))[0] + 1
  return [p for p, k in zip(np.split(xy, cuts), np.split(keep, cuts))
          if k[0] and len(p) >= 2]


def corridor_map(rng, *, length=320.0, curved=False, n_fwd=2, n_bwd=2,
                 lane_width=3.6, median_width=0.0, uturn=False, merge=False,
                 parking=(False, False), speed_limit=13.0, crosswalk=None,
                 bike=(False, False), freeway=False,
                 merge_length=MERGE_TAPER, side_streets=False):
  """A multi-lane road. See the module docstring.

  `bike`: a bike lane outside the outer forward (backward) lane, inside
  any parking strip (not with `merge`). `freeway`: its lanes are written
  as freeway lanes (WOMD type 1). `merge_length`: the lane drop's taper
  length range (m).

  Returns a `RoadMap` whose `info` has 'corridor' (a `Corridor`), 'bike'
  (the bike lanes' ids) and, with
  `uturn`, 'uturn' (connector lane id, station) and, with `merge`, 'merge'
  (drop lane id, station range), and with `crosswalk` (a fraction of the
  length) a mid-block crosswalk there, 'crosswalk' (station, walkway ids
  from the right kerb and from the left one).
  """
  ids = _Ids()
  ref = _reference_line(rng, length, curved)
  num = len(ref)
  w = lane_width
  m2 = median_width / 2 if n_bwd else 0.0
  shoulder = [2.6 if p else float(rng.uniform(0.3, 0.8)) for p in parking]
  if merge and bike[0]:
    raise ValueError('corridor_map: a bike lane along a lane drop (merge) '
                     'is not modelled')
  bike = (bike[0], bike[1] and n_bwd > 0)
  bike_w = [BIKE_LANE_WIDTH if b else 0.0 for b in bike]
  shoulder = [s + b for s, b in zip(shoulder, bike_w)]
  n_f_total = n_fwd + (1 if merge else 0)
  station = np.arange(num)
  fwd_offset = [np.full(num, -(m2 + w / 2 + i * w)) for i in range(n_f_total)]
  bwd_offset = [np.full(num, m2 + w / 2 + i * w) for i in range(n_bwd)]
  right_edge = np.full(num, -(m2 + n_f_total * w + shoulder[0]))
  info = {}
  # Lane drop: the outermost forward lane tapers into its neighbour.
  if merge:
    i_ds = int(num * rng.uniform(0.45, 0.55))
    i_de = i_ds + int(rng.uniform(*merge_length) / _SPACING)
    blend = _smoothstep((station - i_ds) / (i_de - i_ds))
    fwd_offset[-1] = fwd_offset[-1] + blend * w
    right_edge = right_edge + blend * w
    info['merge'] = {'start': i_ds, 'end': i_de}
  # U-turn opening in the median.
  if uturn:
    i_u = int(num * rng.uniform(0.5, 0.6))
    radius = (median_width + 2 * w) / 2
    open0 = i_u - int(4.0 / _SPACING)
    open1 = i_u + int((radius + 9.0) / _SPACING)
    info['uturn'] = {'station': i_u, 'open': (open0, open1), 'radius': radius}
  left_edge = np.full(num, m2 + n_bwd * w + shoulder[1]) if n_bwd else np.full(
      num, shoulder[1])
  streets = []
  if side_streets:
    clear = int(SIDE_STREET_CLEARANCE / _SPACING)
    blocked = []
    if merge:
      blocked.append((info['merge']['start'], info['merge']['end']))
    if uturn:
      blocked.append(info['uturn']['open'])
    if crosswalk is not None:
      blocked.append((int(num * crosswalk),) * 2)
    blocked = [(a - clear, b + clear) for a, b in blocked]
    # No right-side street along a lane drop's lanes (the kerb lane changes
    # at the taper); one-way corridors have no left kerb lanes.
    sides = ([] if merge else [-1]) + ([1] if n_bwd else [])
    streets = _plan_side_streets(rng, num, sides=sides,
                                 blocked={-1: blocked, 1: blocked})
  left_turns = n_bwd > 0 and median_width == 0
  cuts_at = _side_street_cuts(streets, fwd_offset, bwd_offset, right_edge,
                              left_edge, left_turns, num,
                              uncut=[('fwd', n_f_total - 1)] if merge else [])

  lanes = {}
  fwd, bwd = [], []

  def add_lane(xy, **kw):
    lane_id = ids()
    kw.setdefault('freeway', freeway)
    kw.setdefault('speed_limit', speed_limit)
    lanes[lane_id] = lane_graph.Lane(lane_id, xy, **kw)
    return lane_id

  # Forward lanes, split where other lanes join or leave them.
  for i in range(n_f_total):
    cuts = [0, num - 1]
    if merge and i == n_f_total - 2:
      cuts.append(info['merge']['end'])
    if merge and i == n_f_total - 1:
      cuts = [0, info['merge']['end']]
    if uturn and i == 0:
      cuts.append(info['uturn']['station'])
    fwd.append(_segmented_lane(
        ref, fwd_offset[i], _merge_cuts(cuts, cuts_at.get(('fwd', i), {})),
        True, add_lane, lanes))
  for i in range(n_bwd):
    cuts = [0, num - 1]
    if uturn and i == n_bwd - 1:
      cuts.append(info['uturn']['station'])
    bwd.append(_segmented_lane(
        ref, bwd_offset[i], _merge_cuts(cuts, cuts_at.get(('bwd', i), {})),
        False, add_lane, lanes))
  bike_lanes = []
  if bike[0]:
    xy = polyline.offset(ref, -(m2 + n_f_total * w + bike_w[0] / 2))
    bike_lanes.append(add_lane(xy, kind='bike', freeway=False))
  if bike[1]:
    xy = polyline.offset(ref, m2 + n_bwd * w + bike_w[1] / 2)[::-1].copy()
    bike_lanes.append(add_lane(xy, kind='bike', freeway=False))
  for lane_id in bike_lanes:
    lanes[lane_id].speed_limit = BIKE_SPEED_LIMIT
  info['bike'] = bike_lanes
  if merge:
    drop = fwd[-1][0][2]
    lanes[drop].priority = 0
    target = [seg for seg in fwd[-2] if seg[0] == info['merge']['end']][0][2]
    lanes[drop].successors.append(target)
    info['merge']['drop_lane'] = drop
    info['merge']['target_lane'] = target
  if uturn:
    i_u = info['uturn']['station']
    start = polyline.offset(ref, fwd_offset[0])[i_u]
    end = polyline.offset(ref, bwd_offset[-1])[i_u]
    h = polyline.headings(ref)[i_u]
    centre = (start + end) / 2
    r = np.linalg.norm(end - start) / 2
    ang = np.linspace(0.0, np.pi, max(int(np.pi * r / _SPACING), 8))
    # Left turn around `centre`: start is at angle h - pi/2 from it.
    phi = h - np.pi / 2 + ang
    arc = centre + r * np.stack([np.cos(phi), np.sin(phi)], -1)
    uturn_id = add_lane(arc, priority=0, turn='uturn', in_map=True)
    inner = [seg for seg in fwd[0] if seg[1] == i_u][0][2]
    outer_after = [seg for seg in bwd[-1] if seg[1] == i_u][0][2]
    lanes[inner].successors.append(uturn_id)
    lanes[uturn_id].successors.append(outer_after)
    info['uturn'].update(lane=uturn_id, from_lane=inner, to_lane=outer_after)

  side = _build_side_streets(streets, ref, lanes, fwd, bwd, right_edge,
                             left_edge, add_lane, rng)
  side_strips, side_caps, side_lines, side_stops, side_crosswalks = side

  # Drivable area and medians; side streets get kerb fillets (closed before
  # the medians are cut out, so that closing cannot fill them).
  area = _strip(ref, left_edge, right_edge)
  if not area.is_valid:
    # The 0.6 pi cap in `_reference_line` bounds only the total turn: an arc
    # can still loop (e.g. -270 deg then +155 deg) and lay the road across
    # itself, where no junction is modelled and GEOS cannot union the side
    # streets with it. Refused (the generator resamples) rather than
    # repaired, so that every road that does not cross itself is unchanged.
    raise ValueError('corridor_map: the road crosses itself; '
                     f'{shapely.is_valid_reason(area)}')
  if side_strips:
    area = _close(ops.unary_union([area, *side_strips]))
  medians = geometry.Polygon()
  if n_bwd and median_width > 0:
    pieces = []
    spans = [(0, num - 1)]
    if uturn:
      o0, o1 = info['uturn']['open']
      spans = [(0, o0), (o1, num - 1)]
    for a, b in spans:
      seg = ref[a:b + 1]
      pieces.append(_strip(seg, np.full(len(seg), m2), np.full(len(seg), -m2)))
    medians = ops.unary_union(pieces)
    area = area.difference(medians)
  caps = [(polyline.offset(ref[:2], [right_edge[0]] * 2)[0],
           polyline.offset(ref[:2], [left_edge[0]] * 2)[0]),
          (polyline.offset(ref[-2:], [right_edge[-1]] * 2)[-1],
           polyline.offset(ref[-2:], [left_edge[-1]] * 2)[-1])] + side_caps
  edges = _edges(area, medians, caps)

  # Painted lines: broken white between same-direction lanes, double yellow
  # between directions when there is no median, solid white at shoulders.
  lines = []
  for group, offs in ((fwd_offset, -1), (bwd_offset, 1)):
    for i in range(len(group) - 1):
      off = (group[i] + group[i + 1]) / 2
      stop = num
      if merge and group is fwd_offset and i == len(group) - 2:
        stop = info['merge']['start']
      lines.append((MapType.ROAD_LINE_BROKEN_SINGLE_WHITE,
                    polyline.offset(ref[:stop], off[:stop])))
  if n_bwd and median_width == 0:
    centre = (MapType.ROAD_LINE_SOLID_DOUBLE_YELLOW,
              MapType.ROAD_LINE_SOLID_DOUBLE_YELLOW,
              MapType.ROAD_LINE_BROKEN_SINGLE_YELLOW,
              MapType.ROAD_LINE_PASSING_DOUBLE_YELLOW)[int(rng.integers(4))]
    lines.append((centre, ref.copy()))
  for side, edge, lanes_off in ((0, right_edge, fwd_offset[-1]),
                                (1, left_edge, bwd_offset[-1] if n_bwd else None)):
    if lanes_off is None or shoulder[side] < 1.0:
      continue
    sign = -1 if side == 0 else 1
    keep = ~_open_kerb(streets, sign, num)
    kerb_lines = [polyline.offset(ref, lanes_off + sign * w / 2)]
    if bike[side] and parking[side]:
      kerb_lines.append(polyline.offset(ref, lanes_off + sign * (
          w / 2 + bike_w[side])))
    for xy in kerb_lines:
      lines += [(MapType.ROAD_LINE_SOLID_SINGLE_WHITE, piece)
                for piece in _runs(xy, keep)]
  lines += side_lines
  crosswalks = []
  if crosswalk is not None:
    i_c = int(num * crosswalk)
    head = polyline.headings(ref)[i_c]
    u = np.array([np.cos(head), np.sin(head)])
    n = np.array([-u[1], u[0]])
    lo, hi = right_edge[i_c], left_edge[i_c]
    half = CROSSWALK_WIDTH / 2
    centre = ref[i_c]
    crosswalks.append(np.array([centre - half * u + lo * n,
                                centre + half * u + lo * n,
                                centre + half * u + hi * n,
                                centre - half * u + hi * n]))
    # Walkways from kerb to kerb, a pace beyond each (unsignalled: walkers
    # have right of way once on it, as at a zebra crossing).
    line = polyline.resample(np.stack([centre + (lo - 1.0) * n,
                                       centre + (hi + 1.0) * n]), _SPACING)
    walks = tuple(add_lane(xy, kind='walk', priority=3, in_map=False)
                  for xy in (line, line[::-1].copy()))
    for wid in walks:
      lanes[wid].speed_limit = 1.4
    info['crosswalk'] = {'station': i_c, 'walk': walks}
  crosswalks += side_crosswalks
  info['side_streets'] = streets
  info['chains'] = {l: [seg[2] for seg in segs] for segs in fwd + bwd
                    for _, _, l in segs}
  info['corridor'] = Corridor(ref, fwd, bwd, fwd_offset, bwd_offset, w)
  info['edges_offsets'] = (right_edge, left_edge)
  info['parking'] = [(parking[0], right_edge + 1.3), (parking[1],
                                                      left_edge - 1.3)]
  return RoadMap(lanes=lanes, lines=lines, edges=edges, crosswalks=crosswalks,
                 stop_signs=side_stops, lights=[], area=area, info=info)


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


def intersection_map(rng, *, arms=(0, 1, 2, 3), signalled=True,
                     lane_width=3.5, num_steps=121, arm_length=None,
                     speed_limit=12.0, left_lanes=None, n_in=None, n_out=None,
                     parking=None, signal_plan=None, stop_arms=None,
                     side_streets=False):
  """A 4-way (or T, with three `arms`) junction centred at the origin.

  Arm k points along angle k * 90 degrees. Vehicles drive on the right:
  inbound lanes lie left of the arm's outward direction. With `signalled`,
  every inbound lane has a light with a two-phase plan (arms 0/2 vs 1/3,
  permitted left turns); otherwise all-way stop signs (4-way) or a stop on
  the stem (T: the arm opposite the missing one), or stop signs on
  `stop_arms` only (a two-way stop: the other arms have right of way).
  With `side_streets`, the arms meet side streets and driveways along
  their kerbs (right turns in and out only), so the junction sits in a
  street network; each arm's lanes then split into segments
  (`info['chains']`: segment id -> the lane's segments in driving order;
  'inbound' and 'outbound' name the segments at the junction).
  """
  ids = _Ids()
  w = lane_width
  arms = tuple(arms)
  four_way = len(arms) == 4
  left_lanes = left_lanes or {}
  n_in = n_in or {}
  n_out = n_out or {}
  parking = parking or {}
  stem = None if four_way else [a for a in arms if (a + 2) % 4 not in arms][0]
  spec = {}
  for k in arms:
    has_left = left_lanes.get(k, bool(rng.random() < 0.6))
    if stem is not None and k == stem:
      has_left = False
    through = n_in.get(k, int(rng.integers(1, 3)))
    outs = n_out.get(k, int(rng.integers(1, 3)))
    park = parking.get(k, bool(rng.random() < 0.6))
    shoulder = 2.6 if park else float(rng.uniform(0.3, 0.7))
    spec[k] = dict(left=has_left, through=through, out=outs, park=park,
                   shoulder=shoulder,
                   length=arm_length or float(rng.uniform(130.0, 200.0)))
  half_in = {k: (spec[k]['through'] + spec[k]['left']) * w + spec[k]['shoulder']
             for k in arms}
  half_out = {k: spec[k]['out'] * w + spec[k]['shoulder'] for k in arms}
  stop_dist = max(max(half_in.values()), max(half_out.values())) + 5.0

  def frame(k):
    ang = k * np.pi / 2
    u = np.array([np.cos(ang), np.sin(ang)])
    return u, np.array([-u[1], u[0]])

  lanes = {}

  def add_lane(xy, **kw):
    lane_id = ids()
    kw.setdefault('speed_limit', speed_limit)
    lanes[lane_id] = lane_graph.Lane(lane_id, np.asarray(xy, np.float64), **kw)
    return lane_id

  inbound, outbound, lines, crosswalks, stops = {}, {}, [], [], []
  strips, caps = [], []
  walk = {}
  chains, all_streets = {}, []
  for k in arms:
    u, n = frame(k)
    sp = spec[k]
    length = sp['length']
    d = np.arange(length, stop_dist - 1e-9, -_SPACING)
    # The arm as a corridor running outwards from the junction: outbound
    # lanes forward (right of it), inbound lanes backward.
    ref = d[::-1, None] * u
    num = len(ref)
    n_lanes_in = sp['through'] + sp['left']
    in_offset = [np.full(num, w / 2 + j * w) for j in range(n_lanes_in)]
    out_offset = [np.full(num, -(w / 2 + j * w)) for j in range(sp['out'])]
    right_edge = np.full(num, -half_out[k])
    left_edge = np.full(num, half_in[k])
    streets = []
    if side_streets:
      streets = _plan_side_streets(
          rng, num, sides=(-1, 1), blocked={},
          start_clearance=ARM_SIDE_STREET_CLEARANCE)
    cuts_at = _side_street_cuts(streets, out_offset, in_offset, right_edge,
                                left_edge, False, num)
    in_segs = [_segmented_lane(ref, o, _merge_cuts([0, num - 1], cuts_at.get(
        ('bwd', j), {})), False, add_lane, lanes)
               for j, o in enumerate(in_offset)]
    out_segs = [_segmented_lane(ref, o, _merge_cuts([0, num - 1], cuts_at.get(
        ('fwd', j), {})), True, add_lane, lanes)
                for j, o in enumerate(out_offset)]
    for segs in out_segs + in_segs:
      for _, _, lane_id in segs:
        chains[lane_id] = [l for _, _, l in segs]
    inbound[k] = [segs[-1][2] for segs in in_segs]
    outbound[k] = [segs[0][2] for segs in out_segs]
    side = _build_side_streets(streets, ref, lanes, out_segs, in_segs,
                               right_edge, left_edge, add_lane, rng)
    strips += side[0]
    caps += side[1]
    lines += side[2]
    stops += side[3]
    crosswalks += side[4]
    all_streets += streets
    strips.append(geometry.Polygon([
        -half_out[k] * n, length * u - half_out[k] * n,
        length * u + half_in[k] * n, half_in[k] * n]))
    caps.append((length * u - half_out[k] * n, length * u + half_in[k] * n))
    # Lines along the arm (outside the junction box).
    dd = np.arange(length, stop_dist - 1e-9, -_SPACING)
    for j in range(1, n_lanes_in):
      kind = (MapType.ROAD_LINE_SOLID_SINGLE_WHITE if sp['left'] and j == 1
              else MapType.ROAD_LINE_BROKEN_SINGLE_WHITE)
      lines.append((kind, dd[:, None] * u + (j * w) * n))
    for j in range(1, sp['out']):
      lines.append((MapType.ROAD_LINE_BROKEN_SINGLE_WHITE,
                    dd[::-1, None] * u - (j * w) * n))
    lines.append((MapType.ROAD_LINE_SOLID_DOUBLE_YELLOW,
                  dd[::-1, None] * u + 0.0 * n))
    # Crosswalk across the arm just inside the stop line.
    c0, c1 = stop_dist - 4.5, stop_dist - 1.0
    crosswalks.append(np.array([
        c0 * u - half_out[k] * n, c1 * u - half_out[k] * n,
        c1 * u + half_in[k] * n, c0 * u + half_in[k] * n]))
    mid = (c0 + c1) / 2
    a = mid * u - (half_out[k] + 2.0) * n
    b = mid * u + (half_in[k] + 2.0) * n
    line = polyline.resample(np.stack([a, b]), _SPACING)
    # With signals, pedestrians walking on their phase have right of way
    # over turning cars; at stop-controlled junctions they cross in gaps
    # (vehicles still never drive into a pedestrian on the crosswalk).
    walk_prio = 3 if signalled else 0
    walk[k] = (add_lane(line, kind='walk', priority=walk_prio,
                        speed_limit=1.4, in_map=False),
               add_lane(line[::-1].copy(), kind='walk', priority=walk_prio,
                        speed_limit=1.4, in_map=False))
  # Connectors.
  connectors = {}
  for k in arms:
    u, n = frame(k)
    sp = spec[k]
    through_lanes = inbound[k][1:] if sp['left'] else inbound[k]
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
      p0, p1 = lanes[src].xy[-1], lanes[dst].xy[0]
      d0 = -u
      d1 = frame(arm)[0]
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
        q0 = (half_out[arm] + _CURB_RADIUS) * u + o_in * n
        q1 = o_out * u + (half_in[k] + _CURB_RADIUS) * n
        arc = polyline.bezier(q0, d0, q1, d1)
        xy = np.concatenate([
            polyline.resample(np.stack([p0, q0]), _SPACING)[:-1], arc,
            polyline.resample(np.stack([q1, p1]), _SPACING)[1:]])
      else:
        xy = polyline.bezier(p0, d0, p1, d1)
      prio = {'straight': 2, 'right': 2, 'left': 1}[turn]
      if stop_arms is not None and not signalled:
        prio = 0 if k in stop_arms else prio
      elif stem is not None:
        prio = 0 if k == stem else prio
      elif not signalled:
        prio = 1
      cid = add_lane(xy, priority=prio, turn=turn, speed_limit=speed_limit)
      lanes[src].successors.append(cid)
      lanes[cid].successors.append(dst)
      connectors[(k, turn, src)] = cid
  # Signals / stop signs at the end of inbound lanes.
  lights = []
  plan_info = None
  if signalled:
    plan, plan_info = signal_plan or _signal_plan(rng, num_steps, arms)
    for k in arms:
      for lane_id in inbound[k]:
        lanes[lane_id].light = len(lights)
        lights.append(TrafficLight(lane_id, lanes[lane_id].xy[-1].copy(),
                                   plan[k].copy()))
    # Pedestrians cross arm k while the crossing traffic (arm k+1) has green.
    for k in arms:
      other = plan[(k + 1) % 4] if (k + 1) % 4 in plan else plan[(k + 3) % 4]
      for wid in walk[k]:
        lanes[wid].light = len(lights)
        lights.append(TrafficLight(wid, lanes[wid].xy[0].copy(),
                                   other.copy()))
  else:
    for k in arms:
      if stop_arms is not None and k not in stop_arms:
        continue
      if stop_arms is None and stem is not None and k != stem:
        continue
      u, n = frame(k)
      for lane_id in inbound[k]:
        lanes[lane_id].stop_sign = True
      stops.append(stop_dist * u + (half_in[k] + 0.6) * n)
  area = _close(ops.unary_union(strips))
  edges = _edges(area, None, caps)
  info = {'arms': arms, 'spec': spec, 'inbound': inbound, 'outbound': outbound,
          'connectors': connectors, 'stop_dist': stop_dist, 'walk': walk,
          'signalled': signalled, 'stem': stem, 'plan': plan_info,
          'half_in': half_in, 'half_out': half_out, 'frame': None,
          'side_streets': all_streets, 'chains': chains}
  # Parking along inbound/outbound shoulders, away from the junction.
  info['parking'] = {}
  for k in arms:
    u, n = frame(k)
    if spec[k]['park']:
      info['parking'][k] = (u, n, half_in[k] - 1.3, -(half_out[k] - 1.3),
                            stop_dist + 14.0, spec[k]['length'] - 3.0)
  # Only lanes (not walkways) with lights count; walkway lights are kept
  # internally but must not be written (WOMD lights control lanes).
  return RoadMap(lanes=lanes, lines=lines, edges=edges, crosswalks=crosswalks,
                 stop_signs=stops, lights=lights, area=area, info=info)


def finalize(road_map: RoadMap) -> RoadMap:
  """Computes the conflict zones of the map's lanes."""
  road_map.conflicts = lane_graph.find_conflicts(road_map.lanes)
  return road_map
