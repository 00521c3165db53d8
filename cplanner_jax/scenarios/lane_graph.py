"""The lane graph a generated map is made of, and its conflict zones.

A `Lane` is a directed centre line (or a pedestrian walkway) with successors.
Lanes that come closer than a vehicle width without being consecutive form a
*conflict zone* (crossing, merging or diverging); the traffic model resolves
right of way on these zones (`traffic.py`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cplanner_jax.scenarios import polyline

# Lanes whose centres come within this distance can hold overlapping vehicles.
CONFLICT_DISTANCE = 3.0
# Heading difference below which a zone is "same direction" (merge/diverge).
SAME_DIRECTION_ANGLE = np.deg2rad(35.0)

CROSS, MERGE, DIVERGE = 0, 1, 2


@dataclasses.dataclass
class Lane:
  """A directed lane centre line sampled about every 0.5 m.

  Attributes:
    id: roadgraph polyline id (unique within the map).
    xy: `[P, 2]` points in driving order.
    kind: 'drive' (vehicles), 'bike' (a bike lane: cyclists; it runs
      beside the drive lanes and conflicts only with walkways and with the
      left and right turns that cross it) or 'walk' (pedestrian paths, not
      in the map).
    successors: ids of the lanes that continue this one.
    priority: right of way inside conflict zones (higher goes first; equal
      priority means first come, first served).
    speed_limit: m/s.
    light: index of the traffic light at the lane's end (its stop line), -1.
    stop_sign: whether vehicles must stop at the lane's end.
    turn: 'straight', 'left', 'right' or 'uturn' (connectors), for routing.
    in_map: whether the lane is written into the roadgraph (type 2, or 1
      with `freeway`; bike lanes type 3).
    freeway: a freeway lane.
    route_weight: the relative chance that a random route takes this lane
      where its predecessor branches (side-street turns are less likely
      than going on).
  """

  id: int
  xy: np.ndarray
  kind: str = 'drive'
  successors: list = dataclasses.field(default_factory=list)
  priority: int = 2
  speed_limit: float = 13.0
  light: int = -1
  stop_sign: bool = False
  turn: str = 'straight'
  in_map: bool = True
  freeway: bool = False
  route_weight: float = 1.0

  def __post_init__(self):
    self.s = polyline.arc_length(self.xy)
    self.length = float(self.s[-1])


@dataclasses.dataclass
class Conflict:
  """Zone `[a_in, a_out]` along lane a that conflicts with `[b_in, b_out]`."""

  lane_a: int
  lane_b: int
  a_in: float
  a_out: float
  b_in: float
  b_out: float
  kind: int


def find_conflicts(lanes: dict[int, Lane]) -> list[Conflict]:
  """All conflict zones between lanes that are not consecutive.

  Returned once per unordered pair and direction (a, b) and (b, a).
  """
  ids = sorted(lanes)
  pred = {i: set() for i in ids}
  for i in ids:
    for j in lanes[i].successors:
      if j in pred:
        pred[j].add(i)
  heads = {i: polyline.headings(lanes[i].xy) for i in ids}
  # Coarse pass on every 8th point (<= 4 m apart, plus the last): a spatial
  # hash with cells of the search radius finds the candidate lane pairs.
  fine_index = [np.concatenate([np.arange(0, len(lanes[i].xy), 8),
                                [len(lanes[i].xy) - 1]]) for i in ids]
  coarse = [lanes[i].xy[f] for i, f in zip(ids, fine_index)]
  radius = CONFLICT_DISTANCE + 4.5
  cells = {}
  for k, c in enumerate(coarse):
    for key in set(map(tuple, np.floor(c / radius).astype(np.int64).tolist())):
      cells.setdefault(key, set()).add(k)
  pair = np.zeros((len(ids), len(ids)), bool)
  for (cx, cy), members in cells.items():
    near = set()
    for dx in (-1, 0, 1):
      for dy in (-1, 0, 1):
        near |= cells.get((cx + dx, cy + dy), set())
    for k in members:
      pair[k, list(near)] = True
  out = []
  for n, a in enumerate(ids):
    la = lanes[a]
    for m in np.nonzero(pair[n, n + 1:] | pair[n + 1:, n])[0] + n + 1:
      b = ids[m]
      lb = lanes[b]
      if b in la.successors or a in lb.successors:
        continue
      if la.kind == lb.kind == 'walk':
        continue
      # Bike lanes run beside the drive lanes: only left and right turns
      # (into and out of side streets) cross them.
      if {la.kind, lb.kind} == {'bike', 'drive'} and not {
          la.turn, lb.turn} & {'left', 'right'}:
        continue
      dc = np.linalg.norm(coarse[n][:, None] - coarse[m][None], axis=-1)
      near_pairs = np.argwhere(dc < radius)
      if not len(near_pairs):
        continue
      # Fine distances only around the near coarse pairs (9 x 9 points).
      win = np.arange(-4, 5)
      fa = np.clip(fine_index[n][near_pairs[:, 0]][:, None] + win, 0,
                   len(la.xy) - 1)
      fb = np.clip(fine_index[m][near_pairs[:, 1]][:, None] + win, 0,
                   len(lb.xy) - 1)
      d = np.linalg.norm(la.xy[fa][:, :, None] - lb.xy[fb][:, None, :],
                         axis=-1)
      close = d < CONFLICT_DISTANCE
      if not close.any():
        continue
      q, u, w = np.nonzero(close)
      ia = np.unique(fa[q, u])
      ib = np.unique(fb[q, w])
      best = np.unravel_index(np.argmin(d), d.shape)
      k = (fa[best[0], best[1]], fb[best[0], best[2]])
      dh = abs((heads[a][k[0]] - heads[b][k[1]] + np.pi) % (2 * np.pi) - np.pi)
      if la.kind == 'walk' or lb.kind == 'walk' or dh > SAME_DIRECTION_ANGLE:
        kind = CROSS
      elif pred[a] & pred[b] or ia[0] == 0 and ib[0] == 0:
        kind = DIVERGE
      else:
        kind = MERGE
      a_in, a_out = la.s[ia[0]], la.s[ia[-1]]
      b_in, b_out = lb.s[ib[0]], lb.s[ib[-1]]
      out.append(Conflict(a, b, a_in, a_out, b_in, b_out, kind))
      out.append(Conflict(b, a, b_in, b_out, a_in, a_out, kind))
  return out
