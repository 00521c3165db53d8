"""Off-road: sign convention, nearest-point rules, grid index vs brute force."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import metrics_helpers as mh
from cplanner_jax.sim import metrics
from cplanner_jax.sim.metrics import offroad as offroad_lib

_signed = jax.jit(metrics.signed_distance_to_road_edge)
_nearest = jax.jit(metrics.nearest_road_edge)
_build = jax.jit(metrics.build_road_edge_index,
                 static_argnames=('grid_size',))
_nearest_grouped = jax.jit(metrics.nearest_road_edge,
                           static_argnames=('group_size', 'block_width'))
_signed_grouped = jax.jit(metrics.signed_distance_to_road_edge,
                          static_argnames=('group_size', 'block_width'))


def _both(points, roadgraph, grid_size=32):
  """(brute force, grid) signed distances and the grid's certificate."""
  rg = jax.tree.map(jnp.asarray, roadgraph)
  q = jnp.asarray(points, jnp.float32)
  brute, _ = _signed(q, rg, None)
  grid, certified = _signed(q, rg, _build(rg, grid_size=grid_size))
  return np.asarray(brute), np.asarray(grid), np.asarray(certified)


def test_sign_inside_and_outside_a_rectangle_of_road_edges():
  # Road edge around [0, 20] x [0, 10], counter-clockwise: road inside.
  road = mh.rectangle_road(0, 0, 20, 10)
  points = [(10, 5, 0), (10, -3, 0), (25, 5, 0), (10, 12, 0), (-1, -1, 0),
            (1, 1, 0), (19.5, 9, 0), (10, -60, 0), (95, 5, 0)]
  expected = [-5, 3, 5, 2, np.sqrt(2), -1, -0.5, 60, 75]
  brute, grid, certified = _both(points, road)
  np.testing.assert_allclose(brute, expected, rtol=1e-5, atol=1e-5)
  np.testing.assert_allclose(grid, expected, rtol=1e-5, atol=1e-5)
  # Near the edges the grid's answer is certified exact.
  assert certified[[4, 5, 6]].all()


def test_clockwise_edges_flip_the_sign():
  road = mh.rectangle_road(0, 0, 20, 10)
  reverse = jax.tree.map(lambda a: a, road)
  order = np.arange(len(road.x))[::-1]
  reverse = reverse.replace(
      x=road.x[order], y=road.y[order], z=road.z[order],
      dir_x=-np.roll(road.dir_x[order], -1), dir_y=-np.roll(
          road.dir_y[order], -1), dir_z=road.dir_z[order])
  brute, grid, _ = _both([(10, 5, 0), (10, -3, 0)], reverse)
  np.testing.assert_allclose(brute, [5, -3], rtol=1e-5)
  np.testing.assert_allclose(grid, [5, -3], rtol=1e-5)


def test_previous_point_rule_at_a_concave_vertex():
  # The edge runs east to (0, 0), then turns right (south): the road is
  # y > 0 or x > 0. At (-0.1, 3) the vertex is the nearest sample; its own
  # direction (south) says off-road, the incoming one (east) says on-road,
  # and the smaller cross product (-3) is right.
  line = np.concatenate([mh.sampled_segment((-5, 0), (0, 0))[:-1],
                         mh.sampled_segment((0, 0), (0, -5))])
  road = mh.polylines_to_roadgraph([line], [16])
  vertex = 10
  assert (road.x[vertex], road.y[vertex]) == (0, 0)
  q = jnp.asarray([[-0.1, 3.0, 0.0]])
  assert int(_nearest(q, jax.tree.map(jnp.asarray, road), None).index[0]) == (
      vertex)
  brute, grid, _ = _both(q, road)
  np.testing.assert_allclose(brute, [-np.hypot(0.1, 3.0)], rtol=1e-5)
  np.testing.assert_allclose(grid, brute, rtol=1e-6)
  # A different polyline id before the vertex disables the rule.
  split = road.replace(ids=np.where(np.arange(len(road.x)) < vertex, 7,
                                    road.ids))
  brute, _, _ = _both(q, split)
  assert brute[0] > 0


def test_height_counts_twice_in_the_nearest_search():
  # Edge A at z = 0 along y = 0, edge B at z = 3 along y = 4. At
  # (0, 1.5, z=3): A is 1.5 m away in plan but 1.5^2 + (2*3)^2 = 38.25 in
  # the weighted metric; B: 2.5^2 = 6.25.
  a = np.concatenate([mh.sampled_segment((-10, 0), (10, 0)),
                      np.zeros((41, 1))], -1)
  b = np.concatenate([mh.sampled_segment((10, 4), (-10, 4)),
                      np.full((41, 1), 3.0)], -1)
  road = mh.polylines_to_roadgraph([a, b], [15, 15])
  rg = jax.tree.map(jnp.asarray, road)
  q = jnp.asarray([[0.0, 1.5, 3.0]])
  for index in (None, _build(rg, grid_size=32)):
    nearest = _nearest(q, rg, index)
    assert int(road.ids[int(nearest.index[0])]) == 1
    assert float(nearest.distance_sq[0]) == pytest.approx(6.25)


def test_only_road_edge_types_count():
  road = mh.rectangle_road(0, 0, 20, 10, kind=14)  # unknown edge: ignored
  brute, grid, certified = _both([(10, -3, 0)], road)
  assert brute[0] == 0 and grid[0] == 0 and certified[0]


def test_offroad_metric_on_boxes():
  road = mh.rectangle_road(0, 0, 20, 10)
  # Inside; straddling the bottom edge; far outside; inside but invalid.
  x = np.asarray([[10.0], [10.0], [40.0], [10.0]])
  y = np.asarray([[5.0], [0.5], [5.0], [5.0]])
  valid = np.asarray([[1], [1], [1], [0]], bool)
  st = mh.state(mh.trajectory(x, y, length=4.0, width=2.0, valid=valid),
                roadgraph=road)
  brute = jax.jit(lambda s: metrics.compute_offroad(s, None))
  grid = jax.jit(lambda s: metrics.compute_offroad(
      s, metrics.build_metric_context(s, grid_size=32)))
  for fn in (brute, grid):
    result = fn(st)
    np.testing.assert_array_equal(result.value, [0, 1, 1, 0])
    np.testing.assert_array_equal(result.valid, [1, 1, 1, 0])


def _random_map(seed, num_lines=25, num_points=6000):
  rng = np.random.default_rng(seed)
  lines, kinds = [], []
  for _ in range(num_lines):
    n = int(rng.integers(40, 250))
    heading = rng.uniform(-np.pi, np.pi) + np.cumsum(rng.normal(0, 0.05, n))
    xy = rng.uniform(0, 250, 2) + np.cumsum(
        0.5 * np.stack([np.cos(heading), np.sin(heading)], -1), 0)
    z = np.cumsum(rng.normal(0, 0.02, n))[:, None]
    lines.append(np.concatenate([xy, z], -1))
    kinds.append(int(rng.choice([15, 16, 2, 6])))
  return mh.polylines_to_roadgraph(lines, kinds, num_points), rng


def test_grid_equals_brute_force_on_random_maps():
  road, rng = _random_map(0)
  rg = jax.tree.map(jnp.asarray, road)
  edges = np.stack([road.x, road.y, road.z], -1)[road.is_road_edge]
  near = edges[rng.integers(0, len(edges), 3000)] + np.concatenate(
      [rng.normal(0, 1.0, (3000, 2)), rng.normal(0, 0.2, (3000, 1))], -1)
  far = np.concatenate([rng.uniform(-100, 350, (3000, 2)),
                        rng.normal(0, 0.5, (3000, 1))], -1)
  q = jnp.asarray(np.concatenate([near, far]), jnp.float32)
  index = _build(rg, grid_size=128)
  grid = _nearest(q, rg, index)
  brute = _nearest(q, rg, None)
  same = np.asarray(grid.index == brute.index)
  certified = np.asarray(grid.certified)
  # Every certified answer is the brute force's, to the index.
  assert np.all(same[certified])
  # Within 1 m of an edge (plan distance) nearly everything is certified.
  planar = np.hypot(q[:, 0] - road.x[np.asarray(brute.index)],
                    q[:, 1] - road.y[np.asarray(brute.index)])
  assert certified[np.asarray(planar) < 1.0].mean() > 0.95
  # Uncertified answers: the distance error is at most 2 |q - c|, c the
  # centre of the query's (clamped) cell: sqrt(2) cells inside the grid.
  err = np.sqrt(np.asarray(grid.distance_sq)) - np.sqrt(
      np.asarray(brute.distance_sq))
  h, origin = float(index.cell_size), np.asarray(index.origin)
  cell = np.clip(np.floor((np.asarray(q[:, :2]) - origin) / h), 0, 127)
  to_centre = np.linalg.norm(q[:, :2] - (origin + (cell + 0.5) * h), axis=-1)
  # (Never below the brute force's, up to float32 rounding: the two searches
  # are separate programs, and one compiled without fusion measured 1.5e-5.)
  assert err.min() >= -1e-4
  assert np.all(err <= 2 * to_centre + 0.05)
  assert err[to_centre < h].max() <= np.sqrt(2) * h
  # And the off-road sign agrees almost everywhere.
  s_grid, _ = _signed(q, rg, index)
  s_brute, _ = _signed(q, rg, None)
  assert np.mean(np.sign(s_grid) == np.sign(s_brute)) > 0.99


@pytest.mark.womd
@pytest.mark.slow
def test_grid_against_brute_force_on_the_real_map(womd_example_path):
  from cplanner_jax.data import reader  # pylint: disable=g-import-not-at-top
  scenario = next(iter(reader.read_scenarios(str(womd_example_path))))
  rg = jax.tree.map(jnp.asarray, scenario.roadgraph_points)
  # Corners of every valid logged box over the scored frames.
  log = jax.tree.map(lambda a: jnp.asarray(a)[:, 10:90:4].reshape(-1),
                     scenario.log_trajectory)
  valid = np.repeat(np.asarray(log.valid), 4)
  corners = offroad_lib.object_corners_xyz(log).reshape(-1, 3)[valid]
  index = _build(rg, grid_size=128)
  grid = _nearest(corners, rg, index)
  brute = _nearest(corners, rg, None)
  same = np.asarray(grid.index == brute.index)
  certified = np.asarray(grid.certified)
  assert certified.mean() > 0.1
  assert np.all(same[certified])
  s_grid, _ = _signed(corners, rg, index)
  s_brute, _ = _signed(corners, rg, None)
  agree = np.sign(np.asarray(s_grid)) == np.sign(np.asarray(s_brute))
  close = np.sqrt(np.asarray(brute.distance_sq)) < 5.0
  assert agree[close].mean() > 0.999
  assert agree.mean() > 0.95
  # The metric's grouped query: a box's 4 corners share one 4 x 4 block.
  grouped = _nearest_grouped(corners, rg, index, group_size=4, block_width=4)
  assert np.all(np.asarray(grouped.index == brute.index)[
      np.asarray(grouped.certified)])
  s_grouped, _ = _signed_grouped(corners, rg, index, group_size=4,
                                 block_width=4)
  agree = np.sign(np.asarray(s_grouped)) == np.sign(np.asarray(s_brute))
  assert agree[close].mean() > 0.999
  assert agree.mean() > 0.95
