"""Off-road: signed distance of box corners to the nearest road-edge point.

Semantics (`docs/WAYMAX.md`): each of the 4 box corners, with z set to the box
centre's z, is matched to the nearest valid road-edge point (type 15 or 16)
by the squared distance over `(dx, dy, 2 dz)`. With `p = corner - nearest`,
the sign is that of `cross(p, dir)` with the nearest point's direction, or
the previous point's direction where that point has the same polyline id and
gives the smaller cross product. The signed distance is the planar `|p|`
times that sign; positive means off-road (the road lies to the left of a
road edge's direction). An object is off-road if any corner is positive.

"Smaller" is the signed minimum: at a vertex where the edge turns right (a
concave corner of the road) the region beyond the vertex is on the road and
the incoming direction's cross product is the negative one; where it turns
left (convex) both are positive. So the minimum is right in both cases.

Speed. Waymax scans all 20,000 roadgraph points for every corner and step.
Here `build_road_edge_index` runs once per scenario (one sort plus jump
flooding, ~10-25 ms) and builds a uniform `G x G` grid (G = 128, cells ~3 m
on a WOMD map) over the road edges' bounding box plus a margin:
  * the road-edge points bucketed by cell, one contiguous run per cell, and
  * per cell a seed: an edge point near the cell centre, found by jump
    flooding (log2 G + 1 passes over 3 x 3 neighbours).
A query reads the runs of the `W x W` cells around it (at most `M` = 16
points each) plus, for the far field, the seeds of its 3 x 3 cells and
their `+-J` neighbours along the polyline. The off-road metric shares one
such list between a box's 4 corners (`W` = 4 around the box centre): ~340
candidates per object instead of 4 x 20,000.

Exactness. The answer is *certified* equal to the brute-force nearest point
when its weighted distance is strictly below the planar distance from the
query to every unsearched point: to the border of the searched block and to
any cell holding more than `M` points. Uncertified answers (corners farther
than about a cell from every road edge) come from the far-field seeds and
can differ: the distance is then at most `2 |q - c|` above the true one, `c`
the centre of the query's cell (the seed is the nearest point to `c`, up to
jump flooding's rare misses and height terms): `sqrt(2) * cell_size` inside
the grid, growing for queries beyond its margin, which are already more
than `margin` from every road edge. The sign is then that of a road-edge
point about as near, which is where Waymax's own sign is fragile (nearly
equidistant edges of opposite sides). Measured on the real WOMD scenario
over an IDM rollout (28,036 corners of valid objects, frames 10..90): every
certified answer equals the brute force; the off-road sign agrees for
99.96 % of corners within 5 m of a road edge and 96.9 % overall (the
disagreements lie 5-90 m from any edge). `nearest_road_edge(...,
index=None)` is the exact brute force. The evaluator scores the SDC alone
(`metrics.compute_object_metrics`), where the brute force over 4 corners is
cheaper than the grid over all objects, so it uses it by default
(`metrics.exact_offroad`).
"""

from __future__ import annotations

import itertools
from typing import Any

import chex
import jax
import jax.numpy as jnp
from flax import struct

from cplanner_jax.data import datatypes
from cplanner_jax.sim import geometry
from cplanner_jax.sim.dynamics.base import get_frame
from cplanner_jax.sim.metrics.base import MetricResult, vmap_over_batch

# Waymax weights the height difference twice in the nearest-point search.
Z_WEIGHT = 2.0
# A box's 4 corners share one candidate list from this many cells a side
# around the box centre (cells ~3 m: a car's corners are within 2.5 m).
_CORNER_BLOCK_WIDTH = 4


@struct.dataclass
class RoadEdgeIndex:
  """Per-scenario spatial index of the road-edge points (`C = G * G`).

  Attributes:
    sorted_x, sorted_y, sorted_z: `[..., R]` float32 coordinates of the
      road-edge points grouped by cell (others last), so that a query reads
      a cell's points as one contiguous run. (Separate 1-D arrays gather
      about twice as fast as packed rows on CPU, and one copy of the points,
      not one per neighbouring cell, keeps a batch's working set in cache.)
    sorted_index: `[..., R]` int32 their roadgraph indices.
    cell_start: `[..., C]` int32 first position of each cell's run.
    cell_count: `[..., C]` int32 road-edge points in the cell.
    cell_seed: `[..., C]` int32 roadgraph index of an edge point near the
      cell centre (-1 without road edges).
    origin: `[..., 2]` float32 world xy of the grid's lower-left corner.
    cell_size: `[...]` float32 metres.
    has_edges: `[...]` bool.
    grid_size, max_points_per_cell, polyline_window, seed_radius: static
      `G`, `M`, `J`, `sr`.
  """

  sorted_x: jax.Array
  sorted_y: jax.Array
  sorted_z: jax.Array
  sorted_index: jax.Array
  cell_start: jax.Array
  cell_count: jax.Array
  cell_seed: jax.Array
  origin: jax.Array
  cell_size: jax.Array
  has_edges: jax.Array
  grid_size: int = struct.field(pytree_node=False, default=128)
  max_points_per_cell: int = struct.field(pytree_node=False, default=16)
  polyline_window: int = struct.field(pytree_node=False, default=4)
  seed_radius: int = struct.field(pytree_node=False, default=1)


@struct.dataclass
class NearestRoadEdge:
  """Nearest road-edge point per query, `[..., P]`.

  Attributes:
    index: int32 roadgraph index (0 where no road edge exists).
    distance_sq: float32 weighted squared distance (inf without road edges).
    certified: bool, the answer provably equals the brute force.
  """

  index: jax.Array
  distance_sq: jax.Array
  certified: jax.Array


def build_road_edge_index(roadgraph: datatypes.RoadgraphPoints,
                          grid_size: int = 128,
                          max_points_per_cell: int = 16,
                          polyline_window: int = 4,
                          seed_radius: int = 1,
                          margin: float = 20.0) -> RoadEdgeIndex:
  """Builds the grid index of one scenario's road edges (any batch dims).

  Args:
    roadgraph: `[..., R]`.
    grid_size: `G`, cells per side (static).
    max_points_per_cell: `M`, points a query reads from each of its 3 x 3
      cells (a fuller cell leaves the answer uncertified).
    polyline_window: `J`, far-field neighbours read along the polyline.
    seed_radius: far-field seeds are read from `2 sr + 1` cells a side.
    margin: metres added around the road edges' bounding box. Queries
      outside the grid are clamped to its border cells.

  Returns:
    `RoadEdgeIndex` with the batch dims of `roadgraph`.
  """
  if roadgraph.x.ndim > 1:
    return jax.vmap(lambda rg: build_road_edge_index(
        rg, grid_size, max_points_per_cell, polyline_window, seed_radius,
        margin))(roadgraph)
  chex.assert_rank(roadgraph.x, 1)
  g = grid_size
  is_edge = jnp.asarray(roadgraph.is_road_edge)
  x = jnp.asarray(roadgraph.x, jnp.float32)
  y = jnp.asarray(roadgraph.y, jnp.float32)
  z = jnp.asarray(roadgraph.z, jnp.float32)
  has_edges = jnp.any(is_edge)

  big = jnp.float32(1e30)
  lo = jnp.stack([jnp.min(jnp.where(is_edge, x, big)),
                  jnp.min(jnp.where(is_edge, y, big))])
  hi = jnp.stack([jnp.max(jnp.where(is_edge, x, -big)),
                  jnp.max(jnp.where(is_edge, y, -big))])
  lo = jnp.where(has_edges, lo, 0.0)
  hi = jnp.where(has_edges, hi, 1.0)
  origin = lo - margin
  # Square cells keep the certificate a plain Euclidean distance.
  cell_size = (jnp.max(hi - lo) + 2 * margin) / g

  # Bucket the edge points by cell with one sort.
  cell_xy = _cell_of(jnp.stack([x, y], -1), origin, cell_size, g)
  cell = jnp.where(is_edge, cell_xy[..., 0] * g + cell_xy[..., 1], g * g)
  sorted_index = jnp.argsort(cell, stable=True).astype(jnp.int32)
  sorted_cell = cell[sorted_index]
  cells = jnp.arange(g * g, dtype=cell.dtype)
  cell_start = jnp.searchsorted(sorted_cell, cells, side='left')
  cell_end = jnp.searchsorted(sorted_cell, cells, side='right')
  cell_count = (cell_end - cell_start).astype(jnp.int32)
  cell_start = cell_start.astype(jnp.int32)

  seed = _jump_flood_seeds(x, y, sorted_index, cell_start, cell_count,
                           origin, cell_size, g)
  return RoadEdgeIndex(
      sorted_x=x[sorted_index], sorted_y=y[sorted_index],
      sorted_z=z[sorted_index], sorted_index=sorted_index,
      cell_start=cell_start, cell_count=cell_count, cell_seed=seed,
      origin=origin, cell_size=cell_size, has_edges=has_edges, grid_size=g,
      max_points_per_cell=max_points_per_cell,
      polyline_window=polyline_window, seed_radius=seed_radius)


def _cell_of(xy, origin, cell_size, g):
  """`[..., 2]` world xy -> `[..., 2]` int32 cell coordinates (clamped)."""
  ij = jnp.floor((xy - origin) / cell_size).astype(jnp.int32)
  return jnp.clip(ij, 0, g - 1)


def _jump_flood_seeds(x, y, sorted_index, cell_start, cell_count, origin,
                      cell_size, g):
  """`[G * G]` roadgraph index of an edge point near each cell centre."""
  seed = jnp.where(cell_count > 0, sorted_index[cell_start], -1)
  seed = seed.reshape(g, g)
  ij = jnp.stack(jnp.meshgrid(jnp.arange(g), jnp.arange(g), indexing='ij'),
                 -1)
  centre = origin + (ij + 0.5) * cell_size  # [G, G, 2]

  def dist_sq(s):
    d = jnp.stack([x[s] - centre[..., 0], y[s] - centre[..., 1]], -1)
    return jnp.where(s >= 0, jnp.sum(d * d, -1), jnp.inf)

  steps = []
  step = g // 2
  while step >= 1:
    steps.append(step)
    step //= 2
  # One extra unit pass repairs most of jump flooding's misses.
  for step in steps + [1]:
    best, best_d = seed, dist_sq(seed)
    for di, dj in itertools.product((-step, 0, step), repeat=2):
      if di == 0 and dj == 0:
        continue
      shifted = _shift(seed, di, dj)
      d = dist_sq(shifted)
      better = d < best_d
      best = jnp.where(better, shifted, best)
      best_d = jnp.where(better, d, best_d)
    seed = best
  return seed.reshape(-1).astype(jnp.int32)


def _shift(grid, di, dj):
  """`out[i, j] = grid[i + di, j + dj]`, -1 outside."""
  g = grid.shape[0]
  padded = jnp.pad(grid, ((abs(di), abs(di)), (abs(dj), abs(dj))),
                   constant_values=-1)
  return jax.lax.dynamic_slice(padded, (abs(di) + di, abs(dj) + dj), (g, g))


def _dist_sq(query_xyz, x, y, z):
  """Weighted squared distance of `[..., 3]` queries to `[..., K]` points
  (broadcast): `[..., K]`."""
  dx = query_xyz[..., 0:1] - x
  dy = query_xyz[..., 1:2] - y
  dz = Z_WEIGHT * (query_xyz[..., 2:3] - z)
  return dx * dx + dy * dy + dz * dz


def _argmin_lowest_index(dist_sq, idx):
  """Min over the last axis; ties go to the lowest roadgraph index, as in
  the brute force's argmin."""
  best = jnp.min(dist_sq, axis=-1)
  num = jnp.iinfo(jnp.int32).max
  best_idx = jnp.min(jnp.where(dist_sq == best[..., None], idx, num), -1)
  return best_idx, best


def nearest_road_edge(query_xyz: jax.Array,
                      roadgraph: datatypes.RoadgraphPoints,
                      index: RoadEdgeIndex | None = None,
                      group_size: int = 1,
                      block_width: int = 3) -> NearestRoadEdge:
  """Nearest valid road-edge point to each query (unbatched scenario).

  Args:
    query_xyz: `[P, 3]`.
    roadgraph: `[R]`.
    index: from `build_road_edge_index(roadgraph)`; None for brute force.
    group_size: consecutive queries that share one candidate list, read
      around their mean position (4 for the corners of a box: a quarter of
      the gathers). Exactness is unchanged: each query's certificate is its
      own distance to the border of the searched cells.
    block_width: the near field is `block_width` cells a side, as centred
      on the (group's) position as the grid allows.

  Returns:
    `NearestRoadEdge` `[P]`.
  """
  chex.assert_rank(query_xyz, 2)
  rg_x = jnp.asarray(roadgraph.x, jnp.float32)
  rg_y = jnp.asarray(roadgraph.y, jnp.float32)
  rg_z = jnp.asarray(roadgraph.z, jnp.float32)
  is_edge = jnp.asarray(roadgraph.is_road_edge)
  num_points = rg_x.shape[-1]
  if index is None:
    all_idx = jnp.arange(num_points, dtype=jnp.int32)
    d2 = _dist_sq(query_xyz, rg_x[None], rg_y[None], rg_z[None])
    d2 = jnp.where(is_edge[None], d2, jnp.inf)
    best_idx, best = _argmin_lowest_index(d2, all_idx[None])
    best_idx = jnp.where(jnp.isinf(best), 0, best_idx)
    return NearestRoadEdge(best_idx, best, jnp.ones_like(best, bool))

  num_queries = query_xyz.shape[0]
  if num_queries % group_size:
    raise ValueError(f'{num_queries} queries do not split into groups of '
                     f'{group_size}')
  queries = query_xyz.reshape(-1, group_size, 3)  # [P', Q, 3]
  g, m = index.grid_size, index.max_points_per_cell
  window = index.polyline_window
  h = index.cell_size
  anchor = jnp.mean(queries[..., :2], 1)  # [P', 2]
  ij = _cell_of(anchor, index.origin, h, g)
  # Lowest cell of the block: W cells around the anchor, which is clamped
  # into the grid so that the block always covers grid cells.
  u = jnp.clip((anchor - index.origin) / h, 0.0, g - 1e-3)
  width = block_width
  lo_cell = jnp.floor(u - width / 2 + 0.5).astype(jnp.int32)  # [P', 2]

  # Near field: the W x W cells around the group, up to M points each.
  offsets = jnp.asarray(list(itertools.product(range(width), repeat=2)),
                        jnp.int32)
  block = lo_cell[:, None, :] + offsets  # [P', W^2, 2]
  in_grid = jnp.all((block >= 0) & (block < g), -1)
  block_cell = (jnp.clip(block[..., 0], 0, g - 1) * g +
                jnp.clip(block[..., 1], 0, g - 1))
  count = jnp.where(in_grid, index.cell_count[block_cell], 0)  # [P', W^2]
  slot = jnp.arange(m, dtype=jnp.int32)
  pos = jnp.minimum(index.cell_start[block_cell][..., None] + slot,
                    num_points - 1).reshape(block.shape[0], 1, -1)
  near_ok = (slot < count[..., None]).reshape(pos.shape)
  near_idx = index.sorted_index[pos]  # [P', 1, 9M]
  near_d2 = _dist_sq(queries, index.sorted_x[pos], index.sorted_y[pos],
                     index.sorted_z[pos])  # [P', Q, 9M]

  # Far field: seeds of the nearby cells and their polyline neighbours.
  sr = index.seed_radius
  seed_off = jnp.asarray(
      list(itertools.product(range(-sr, sr + 1), repeat=2)), jnp.int32)
  seed_cells = jnp.clip(ij[:, None, :] + seed_off[None], 0, g - 1)
  seeds = index.cell_seed[seed_cells[..., 0] * g + seed_cells[..., 1]]
  along = jnp.arange(-window, window + 1, dtype=jnp.int32)
  far_idx = (seeds[..., None] + along).reshape(seeds.shape[0], 1, -1)
  far_ok = jnp.broadcast_to(seeds[..., None] >= 0,
                            seeds.shape + along.shape).reshape(far_idx.shape)
  far_ok &= (far_idx >= 0) & (far_idx < num_points)
  far_idx = jnp.clip(far_idx, 0, num_points - 1)
  far_ok &= is_edge[far_idx]
  far_d2 = _dist_sq(queries, rg_x[far_idx], rg_y[far_idx], rg_z[far_idx])

  cand_idx, cand_ok, cand_d2 = [near_idx, far_idx], [near_ok, far_ok], [
      near_d2, far_d2]
  if group_size > 1:
    # Far from the road the nearest point can differ between the corners of
    # a box (nearly equidistant edges): each also reads its own cell's seed.
    own = _cell_of(queries[..., :2], index.origin, h, g)  # [P', Q, 2]
    own_seed = index.cell_seed[own[..., 0] * g + own[..., 1]]
    own_idx = own_seed[..., None] + along  # [P', Q, 2J + 1]
    own_ok = (own_seed[..., None] >= 0) & (own_idx >= 0) & (
        own_idx < num_points)
    own_idx = jnp.clip(own_idx, 0, num_points - 1)
    own_ok &= is_edge[own_idx]
    cand_idx.append(own_idx)
    cand_ok.append(own_ok)
    cand_d2.append(_dist_sq(queries, rg_x[own_idx], rg_y[own_idx],
                            rg_z[own_idx]))
  shape = queries.shape[:2]
  widen = lambda xs: jnp.concatenate(
      [jnp.broadcast_to(x, shape + x.shape[-1:]) for x in xs], -1)
  cand_idx = widen(cand_idx)
  d2 = jnp.where(widen(cand_ok), widen(cand_d2), jnp.inf)
  best_idx, best = _argmin_lowest_index(d2, cand_idx)  # [P', Q]
  best_idx = jnp.where(jnp.isinf(best), 0, best_idx)

  # Certificate: planar distance from the query to anything not searched:
  # outside the W x W block (nothing lies beyond the grid's border) or in a
  # cell with more than M points. A query outside the block gets 0.
  q = queries[..., :2]  # [P', Q, 2]
  lo_cell, hi_cell = lo_cell[:, None], lo_cell[:, None] + width
  lo_gap = jnp.where(lo_cell > 0, q - (index.origin + lo_cell * h), jnp.inf)
  hi_gap = jnp.where(hi_cell < g, index.origin + hi_cell * h - q, jnp.inf)
  bound = jnp.minimum(jnp.min(lo_gap, -1), jnp.min(hi_gap, -1))
  cell_lo = index.origin + block[:, None] * h  # [P', 1, 9, 2]
  gap = jnp.maximum(jnp.maximum(cell_lo - q[..., None, :],
                                q[..., None, :] - (cell_lo + h)), 0.0)
  trunc_dist = jnp.where((count > m)[:, None],
                         jnp.sqrt(jnp.sum(gap * gap, -1)), jnp.inf)
  bound = jnp.maximum(jnp.minimum(bound, jnp.min(trunc_dist, -1)), 0.0)
  certified = (best < bound * bound) | ~index.has_edges
  return NearestRoadEdge(best_idx.reshape(-1), best.reshape(-1),
                         certified.reshape(-1))


def signed_distance_to_road_edge(query_xyz: jax.Array,
                                 roadgraph: datatypes.RoadgraphPoints,
                                 index: RoadEdgeIndex | None = None,
                                 group_size: int = 1,
                                 block_width: int = 3
                                 ) -> tuple[jax.Array, jax.Array]:
  """Signed planar distance to the nearest road edge (positive: off-road).

  Args:
    query_xyz: `[P, 3]`.
    roadgraph: `[R]`.
    index, group_size, block_width: see `nearest_road_edge`.

  Returns:
    (`[P]` float32 signed distance, 0 where the map has no road edge;
     `[P]` bool certified).
  """
  nearest = nearest_road_edge(query_xyz, roadgraph, index, group_size,
                              block_width)
  i = nearest.index
  rg = jax.tree.map(jnp.asarray, roadgraph)  # NumPy cannot take traced i
  p = query_xyz[:, :2] - jnp.stack([rg.x[i], rg.y[i]], -1)
  cross = p[:, 0] * rg.dir_y[i] - p[:, 1] * rg.dir_x[i]
  prev = jnp.maximum(i - 1, 0)
  prev_ok = (i > 0) & (rg.ids[prev] == rg.ids[i]) & rg.valid[prev]
  cross_prev = p[:, 0] * rg.dir_y[prev] - p[:, 1] * rg.dir_x[prev]
  cross = jnp.where(prev_ok, jnp.minimum(cross, cross_prev), cross)
  found = jnp.isfinite(nearest.distance_sq)
  signed = jnp.linalg.norm(p, axis=-1) * jnp.sign(cross)
  return jnp.where(found, signed, 0.0).astype(jnp.float32), nearest.certified


def object_boxes(frame: datatypes.Trajectory) -> jax.Array:
  """`[..., N]` frame -> `[..., N, 5]` boxes `(x, y, length, width, yaw)`."""
  return jnp.stack([frame.x, frame.y, frame.length, frame.width, frame.yaw],
                   -1)


def object_corners_xyz(frame: datatypes.Trajectory) -> jax.Array:
  """`[..., N]` frame -> `[..., N, 4, 3]` corners at the centre's z."""
  corners = geometry.box_corners(object_boxes(frame))
  z = jnp.broadcast_to(frame.z[..., None, None], corners.shape[:-1] + (1,))
  return jnp.concatenate([corners, z], -1)


@vmap_over_batch
def compute_offroad(state, context) -> MetricResult:
  """1.0 where any box corner of the object is off-road, `[..., N]`."""
  frame = get_frame(state.sim_trajectory, state.timestep)
  corners = object_corners_xyz(frame)
  n = corners.shape[0]
  signed, _ = signed_distance_to_road_edge(
      corners.reshape(n * 4, 3), state.roadgraph_points,
      _road_edges(context), group_size=4, block_width=_CORNER_BLOCK_WIDTH)
  value = jnp.any(signed.reshape(n, 4) > 0, -1) & frame.valid
  value = value.astype(jnp.float32)
  return MetricResult(value=value, valid=frame.valid)


def _road_edges(context: Any) -> RoadEdgeIndex | None:
  """The index inside a `MetricContext`, or the index itself, or None."""
  if context is None or isinstance(context, RoadEdgeIndex):
    return context
  return context.road_edges
