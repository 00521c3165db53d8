"""Plane geometry the map builders share (host NumPy + shapely).

Road edges are the boundary of the drivable area (union of all road strips,
closed morphologically so that junction corners get curb fillets), oriented
so that the road lies to the LEFT of each edge's direction (exterior rings
counter-clockwise, median holes clockwise): the sign convention of the
off-road metric. Boundary pieces where a road leaves the map are dropped.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely import geometry

from cplanner_jax.data.datatypes import MapType
from cplanner_jax.scenarios import polyline

# Every map polyline is sampled this often (m).
SPACING = 0.5
# Closing radius for curb fillets at junction corners.
CURB_RADIUS = 5.0


def smoothstep(u):
  """0 below 0, 1 above 1, a C1 ramp between."""
  u = np.clip(u, 0.0, 1.0)
  return u * u * (3 - 2 * u)


def strip(ref, left, right):
  """Polygon between lateral offsets `right < left` (`[P]` or scalars)."""
  lft = polyline.offset(ref, left)
  rgt = polyline.offset(ref, right)
  return geometry.Polygon(np.concatenate([rgt, lft[::-1]]))


def road_edges(area, medians, caps):
  """Oriented road-edge polylines from the drivable area.

  Args:
    area: shapely (Multi)Polygon, already without medians.
    medians: shapely geometry of median islands (for typing 16 vs 15).
    caps: list of `(a, b)` segments where roads leave the map.
  """
  area = shapely.make_valid(area)
  polys = [area] if area.geom_type == 'Polygon' else [
      g for g in getattr(area, 'geoms', []) if g.geom_type == 'Polygon']
  cap_lines = (geometry.MultiLineString([list(c) for c in caps]) if caps
               else None)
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
        piece = polyline.resample(piece, SPACING)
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


def close_corners(area):
  """`area` closed by `CURB_RADIUS`: junction corners get curb fillets."""
  return area.buffer(CURB_RADIUS, quad_segs=6).buffer(-CURB_RADIUS,
                                                      quad_segs=6)


def reference_line(rng, length, curved):
  """A road reference line: straight, or arcs and straights (radius 35-400
  m)."""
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


def runs(xy, keep):
  """The pieces of polyline `xy` [P, 2] where `keep` [P] holds."""
  cuts = np.nonzero(np.diff(keep.astype(np.int8)))[0] + 1
  return [p for p, k in zip(np.split(xy, cuts), np.split(keep, cuts))
          if k[0] and len(p) >= 2]


def unit(v):
  """`v` scaled to length 1."""
  v = np.asarray(v, np.float64)
  return v / np.linalg.norm(v)
