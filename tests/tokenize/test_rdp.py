"""RDP against shapely (GEOS Douglas-Peucker) and by hand."""

import numpy as np
import pytest
import shapely

from cplanner_jax.tokenize import rdp as rdp_lib


def _shapely_rdp(points, epsilon):
  line = shapely.LineString(points)
  return np.asarray(shapely.simplify(line, epsilon, preserve_topology=False)
                    .coords)


def _random_polylines(rng, count):
  """Gaussian clouds, random walks, grid walks (exact ties) and loops."""
  for trial in range(count):
    size = int(rng.integers(2, 80))
    kind = trial % 4
    if kind == 0:
      points = rng.normal(size=(size, 2)) * 5
    elif kind == 1:
      points = np.cumsum(rng.normal(size=(size, 2)), 0)
    elif kind == 2:
      points = np.round(np.cumsum(rng.normal(size=(size, 2)), 0) * 2) / 2
    else:
      points = np.cumsum(rng.normal(size=(size, 2)), 0)
      points[-1] = points[0]
    yield points


@pytest.mark.parametrize('epsilon', [0.0, 0.1, 0.5, 2.0])
def test_matches_shapely_on_random_polylines(epsilon):
  rng = np.random.default_rng(int(epsilon * 10))
  for points in _random_polylines(rng, 400):
    np.testing.assert_array_equal(rdp_lib.rdp(points, epsilon),
                                  _shapely_rdp(points, epsilon))


def test_by_hand():
  # The apex is 1 m off the chord: kept for epsilon 0.5, dropped for 1.0
  # (strictly greater is required) and for 2.0.
  points = np.array([[0., 0.], [1., 0.05], [2., 1.], [3., 0.05], [4., 0.]])
  np.testing.assert_array_equal(rdp_lib.rdp_keep_mask(points, 0.5),
                                [True, False, True, False, True])
  np.testing.assert_array_equal(rdp_lib.rdp_keep_mask(points, 1.0),
                                [True, False, False, False, True])
  # Beyond the chord's end the distance is to the end point, not the line.
  overshoot = np.array([[0., 0.], [3., 0.], [1., 0.]])
  np.testing.assert_array_equal(rdp_lib.rdp_keep_mask(overshoot, 1.5),
                                [True, True, True])
  assert rdp_lib.rdp(np.zeros((1, 2)), 0.5).shape == (1, 2)


def _textbook_rdp(points, epsilon):
  """Classic Douglas-Peucker, written independently: recursion, the
  perpendicular distance to the infinite line via the 2-D cross product."""
  if len(points) < 3:
    return points
  start, end = points[0], points[-1]
  inner = points[1:-1]
  chord = end - start
  norm = np.sqrt(chord[0]**2 + chord[1]**2)
  if norm == 0:
    distance = np.sqrt(((inner - start)**2).sum(-1))
  else:
    distance = np.abs(chord[0] * (inner[:, 1] - start[1]) -
                      chord[1] * (inner[:, 0] - start[0])) / norm
  split = int(np.argmax(distance)) + 1
  if distance[split - 1] <= epsilon:
    return points[[0, -1]]
  left = _textbook_rdp(points[:split + 1], epsilon)
  right = _textbook_rdp(points[split:], epsilon)
  return np.concatenate([left[:-1], right])


@pytest.mark.parametrize('epsilon', [0.0, 0.1, 0.5, 2.0])
def test_line_distance_matches_textbook_dp(epsilon):
  rng = np.random.default_rng(100 + int(epsilon * 10))
  for points in _random_polylines(rng, 400):
    np.testing.assert_array_equal(rdp_lib.rdp(points, epsilon, 'line'),
                                  _textbook_rdp(points, epsilon))


def test_line_distance_by_hand():
  # (4, 0.4) lies beyond the end (3, 0) of the chord from (0, 0): it is
  # hypot(1, 0.4) = 1.08 m from the segment but 0.4 m from the line y = 0.
  # With epsilon 0.5 the segment distance keeps it, the line distance not.
  beyond = np.array([[0., 0.], [4., 0.4], [3., 0.]])
  np.testing.assert_array_equal(rdp_lib.rdp_keep_mask(beyond, 0.5),
                                [True, True, True])
  np.testing.assert_array_equal(
      rdp_lib.rdp_keep_mask(beyond, 0.5, distance='line'),
      [True, False, True])
  # The same for the overshoot above: 2 m from the segment, on the line.
  overshoot = np.array([[0., 0.], [3., 0.], [1., 0.]])
  np.testing.assert_array_equal(
      rdp_lib.rdp_keep_mask(overshoot, 1.5, distance='line'),
      [True, False, True])
  # Inside the chord the two distances agree (the apex case above).
  points = np.array([[0., 0.], [1., 0.05], [2., 1.], [3., 0.05], [4., 0.]])
  for epsilon, keep in ((0.5, [True, False, True, False, True]),
                        (1.0, [True, False, False, False, True])):
    np.testing.assert_array_equal(
        rdp_lib.rdp_keep_mask(points, epsilon, distance='line'), keep)
  # A closed section measures the distance to its (coincident) end points:
  # (1, 1) is sqrt(2) = 1.41 m away.
  closed = np.array([[0., 0.], [1., 1.], [0., 0.]])
  np.testing.assert_array_equal(
      rdp_lib.rdp_keep_mask(closed, 1.4, distance='line'), [True] * 3)
  np.testing.assert_array_equal(
      rdp_lib.rdp_keep_mask(closed, 1.5, distance='line'),
      [True, False, True])


def test_bad_input():
  with pytest.raises(ValueError, match='points must be'):
    rdp_lib.rdp(np.zeros((3, 3)), 0.5)
  with pytest.raises(ValueError, match='epsilon'):
    rdp_lib.rdp(np.zeros((3, 2)), -1)
  with pytest.raises(ValueError, match='distance must be'):
    rdp_lib.rdp(np.zeros((3, 2)), 0.5, distance='chord')


@pytest.mark.womd
def test_matches_shapely_on_real_road_edges(womd_example_path):
  from tokenize_helpers import read_first_scenario
  from cplanner_jax.tokenize import static as static_lib
  scenario = read_first_scenario(womd_example_path)
  polylines = static_lib._road_polylines(scenario.roadgraph_points,
                                         latentdriver=False)
  assert len(polylines) > 10
  for points in polylines:
    for epsilon in (0.1, 0.5):
      np.testing.assert_array_equal(rdp_lib.rdp(points, epsilon),
                                    _shapely_rdp(points, epsilon))
