"""Side streets and driveways along a road's kerbs, and the lane cuts
they make.

A corridor (and every junction arm) meets T junctions and driveways along
its kerbs, so that it is a street in a network rather than a lone road:
`plan_side_streets` places them, `side_street_cuts` and `segmented_lane`
split the road's lanes where their turns leave and join it, and
`build_side_streets` lays their lanes, turns, stop signs and crosswalks.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from shapely import geometry

from cplanner_jax.data import libm
from cplanner_jax.data.datatypes import MapType
from cplanner_jax.scenarios import polyline
from cplanner_jax.scenarios.maps.geometry import CURB_RADIUS, SPACING, unit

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


def plan_side_streets(rng, num, *, sides, blocked,
                      start_clearance=SIDE_STREET_CLEARANCE):
  """Side streets and driveways along the kerbs `sides` (-1, +1), clear of
  the reference-index ranges `blocked` ({side: [(i0, i1)]}), at least
  `start_clearance` (m) from the start and `SIDE_STREET_CLEARANCE` from
  the end. Left and right junctions never face each other (T junctions
  only)."""
  clear = int(SIDE_STREET_CLEARANCE / SPACING)
  start = int(start_clearance / SPACING)
  out = []
  for side in sides:
    spans = blocked.get(side, []) + [(0, start), (num - 1 - clear, num - 1)]
    free = lambda i, half: all(i + half < a or i - half > b
                               for a, b in spans)
    s = float(rng.uniform(10.0, SIDE_STREET_SPACING[1]))
    prev_end = 0.0
    while s / SPACING < num:
      lane_w = float(rng.uniform(*SIDE_STREET_LANE_WIDTH))
      parking = bool(rng.random() < SIDE_STREET_PARKING_SHARE)
      street = SideStreet(
          int(s / SPACING), side, 'street',
          2 * (lane_w + parking * SIDE_STREET_PARKING_WIDTH),
          float(rng.uniform(*SIDE_STREET_LENGTH)), lane_width=lane_w,
          crosswalk=bool(rng.random() < SIDE_STREET_CROSSWALK_SHARE),
          parking=parking)
      half = int((street.width / 2 + 20.0) / SPACING)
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
        drive = SideStreet(int(at / SPACING), side, 'driveway',
                           float(rng.uniform(*DRIVEWAY_WIDTH)),
                           float(rng.uniform(*DRIVEWAY_DEPTH)))
        dhalf = int((drive.width / 2 + 4.0) / SPACING)
        if free(drive.station, dhalf) and all(
            abs(o.station - drive.station) * SPACING >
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


def side_street_cuts(streets, fwd_offset, bwd_offset, right_edge, left_edge,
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
    index = lambda a: int(np.clip(i + round(-st.side * a / SPACING), 1,
                                  num - 2))
    half = st.lane_width / 2
    # Right turns leave and join the kerb lane where the kerb's fillet
    # begins (`build_side_streets` rounds them with it).
    st.attach = {'near_div': index(-st.width / 2 - CURB_RADIUS),
                 'near_merge': index(st.width / 2 + CURB_RADIUS)}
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


def merge_cuts(cuts, extra, min_gap=4):
  """`cuts` (reference indices) with a lane's side-street cuts: turn ends
  always, junction centres only where no other cut is within `min_gap`."""
  cuts = set(cuts) | set(extra.get('attach', []))
  for c in extra.get('centre', []):
    if all(abs(c - o) >= min_gap for o in cuts):
      cuts.add(c)
  return sorted(cuts)


def segmented_lane(ref, offset, cuts, forward, add_lane, lanes):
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


def build_side_streets(streets, ref, lanes, fwd, bwd, right_edge, left_edge,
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
    return unit(xy[-1] - xy[-2]) if at_end else unit(xy[1] - xy[0])

  strips, caps, lines, stops, crosswalks = [], [], [], [], []
  for st in streets:
    i = st.station
    h = heads[i]
    u = np.array([libm.cos(h), libm.sin(h)])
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
                                        end - lw / 2 * along]), SPACING)
    arrive = polyline.resample(np.stack([end + lw / 2 * along,
                                         start + lw / 2 * along]), SPACING)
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
        corner = mouth + CURB_RADIUS * out_dir
        if src == st.inbound:
          q = p0 + np.dot(corner - p0, d0) * d0
          xy = np.concatenate([polyline.resample(np.stack([p0, q]),
                                                 SPACING)[:-1],
                               polyline.bezier(q, d0, p1, d1)])
        else:
          q = p1 - np.dot(p1 - corner, d1) * d1
          xy = np.concatenate([polyline.bezier(p0, d0, q, d1),
                               polyline.resample(np.stack([q, p1]),
                                                 SPACING)[1:]])
      else:
        xy = polyline.bezier(p0, d0, p1, d1)
      cid = add_lane(xy, priority=prio, turn=turn, speed_limit=speed,
                     freeway=False, route_weight=SIDE_TURN_WEIGHT)
      lanes[src].successors.append(cid)
      lanes[cid].successors.append(dst)
    st.centre_line = polyline.resample(np.stack([start, end]), SPACING)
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


def open_kerb(streets, side, num):
  """`[num]` bool: reference indices where `side`'s kerb opens onto a side
  street or driveway (painted kerb lines break there)."""
  mask = np.zeros(num, bool)
  for st in streets:
    if st.side == side:
      half = int((st.width / 2 + 2.0) / SPACING)
      mask[max(st.station - half, 0):st.station + half + 1] = True
  return mask
