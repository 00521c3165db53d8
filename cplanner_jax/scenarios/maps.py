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


def corridor_map(rng, *, length=320.0, curved=False, n_fwd=2, n_bwd=2,
                 lane_width=3.6, median_width=0.0, uturn=False, merge=False,
                 parking=(False, False), speed_limit=13.0, crosswalk=None,
                 bike=(False, False), freeway=False,
                 merge_length=MERGE_TAPER):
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

  lanes = {}
  fwd, bwd = [], []

  def add_lane(xy, **kw):
    lane_id = ids()
    kw.setdefault('freeway', freeway)
    lanes[lane_id] = lane_graph.Lane(lane_id, xy, speed_limit=speed_limit, **kw)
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
    cuts = sorted(set(cuts))
    xy = polyline.offset(ref, fwd_offset[i])
    segs = []
    for a, b in zip(cuts[:-1], cuts[1:]):
      segs.append((a, b, add_lane(xy[a:b + 1])))
    for (_, _, l0), (_, _, l1) in zip(segs[:-1], segs[1:]):
      lanes[l0].successors.append(l1)
    fwd.append(segs)
  for i in range(n_bwd):
    cuts = [0, num - 1]
    if uturn and i == n_bwd - 1:
      cuts.append(info['uturn']['station'])
    cuts = sorted(set(cuts), reverse=True)
    xy = polyline.offset(ref, bwd_offset[i])
    segs = []
    for a, b in zip(cuts[:-1], cuts[1:]):
      segs.append((b, a, add_lane(xy[b:a + 1][::-1].copy())))
    for (_, _, l0), (_, _, l1) in zip(segs[:-1], segs[1:]):
      lanes[l0].successors.append(l1)
    bwd.append(segs)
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

  # Drivable area and medians.
  area = _strip(ref, left_edge, right_edge)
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
           polyline.offset(ref[-2:], [left_edge[-1]] * 2)[-1])]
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
    lines.append((MapType.ROAD_LINE_SOLID_SINGLE_WHITE,
                  polyline.offset(ref, lanes_off + sign * w / 2)))
    if bike[side] and parking[side]:
      lines.append((MapType.ROAD_LINE_SOLID_SINGLE_WHITE,
                    polyline.offset(ref, lanes_off + sign * (w / 2 +
                                                             bike_w[side]))))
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
  info['corridor'] = Corridor(ref, fwd, bwd, fwd_offset, bwd_offset, w)
  info['edges_offsets'] = (right_edge, left_edge)
  info['parking'] = [(parking[0], right_edge + 1.3), (parking[1],
                                                      left_edge - 1.3)]
  return RoadMap(lanes=lanes, lines=lines, edges=edges, crosswalks=crosswalks,
                 stop_signs=[], lights=[], area=area, info=info)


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
                     parking=None, signal_plan=None, stop_arms=None):
  """A 4-way (or T, with three `arms`) junction centred at the origin.

  Arm k points along angle k * 90 degrees. Vehicles drive on the right:
  inbound lanes lie left of the arm's outward direction. With `signalled`,
  every inbound lane has a light with a two-phase plan (arms 0/2 vs 1/3,
  permitted left turns); otherwise all-way stop signs (4-way) or a stop on
  the stem (T: the arm opposite the missing one), or stop signs on
  `stop_arms` only (a two-way stop: the other arms have right of way).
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
  for k in arms:
    u, n = frame(k)
    sp = spec[k]
    length = sp['length']
    d = np.arange(length, stop_dist - 1e-9, -_SPACING)
    inbound[k] = []
    n_lanes_in = sp['through'] + sp['left']
    for j in range(n_lanes_in):
      o = w / 2 + j * w
      xy = d[:, None] * u + o * n
      inbound[k].append(add_lane(xy))
    outbound[k] = []
    for j in range(sp['out']):
      o = -(w / 2 + j * w)
      xy = d[::-1, None] * u + o * n
      outbound[k].append(add_lane(xy))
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
        xy = polyline.resample(np.stack([p0, p1]), _SPACING)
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
          'half_in': half_in, 'half_out': half_out, 'frame': None}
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
