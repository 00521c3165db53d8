"""Static preprocessing: polylines, rectangles, splitting, route, padding."""

import dataclasses

import numpy as np
import pytest

from cplanner_jax.data.datatypes import MapType
from cplanner_jax.tokenize import build_static
from cplanner_jax.tokenize import build_static_batch
from tokenize_helpers import LATENTDRIVER
from tokenize_helpers import RAW
from tokenize_helpers import line
from tokenize_helpers import make_scenario
from tokenize_helpers import rectangle_rows

EDGE = MapType.ROAD_EDGE_BOUNDARY
MEDIAN = MapType.ROAD_EDGE_MEDIAN
SDC = dict(x=0.0, y=0.0, yaw=0.0, is_sdc=True, width=2.2)


def test_rectangle_and_split_by_hand():
  # A 25 m edge along +y: one simplified segment, split into ceil(2.5) = 3
  # pieces of 25/3 m; a 4 m median along -x stays one rectangle.
  scenario = make_scenario([SDC], [
      (line([1, 0], [1, 25], 26), EDGE, 3),
      (line([0, -2], [-4, -2], 5), MEDIAN, 4)])
  road = rectangle_rows(build_static(scenario, RAW).road)
  third = 25 / 3
  expected = [[1, third / 2, 0.5, third, np.pi / 2, 0],
              [1, 1.5 * third, 0.5, third, np.pi / 2, 1],
              [1, 2.5 * third, 0.5, third, np.pi / 2, 2],
              [-2, -2, 0.5, 4, np.pi, 0]]
  np.testing.assert_allclose(road, expected, atol=1e-5)


def test_polylines_split_at_gaps_ids_and_types():
  # Same id 5 for all; a validity gap, then a type change, then id 6; a
  # lane centre (type 2) and an unknown edge (14) are ignored.
  valid = np.ones(9, bool)
  valid[3] = False
  scenario = make_scenario([SDC], [
      (line([0, 0], [8, 0], 9), EDGE, 5, valid),  # runs 0-2 and 4-8
      (line([0, 5], [4, 5], 3), MEDIAN, 5),        # type change
      (line([0, 9], [4, 9], 3), MEDIAN, 6),        # id change
      (line([0, 20], [9, 20], 3), 2, 7),           # lane centre
      (line([0, 30], [9, 30], 3), 14, 8)])         # unknown edge
  static = build_static(scenario, RAW)
  road = rectangle_rows(static.road)
  np.testing.assert_allclose(road[:, :2], [[1, 0], [6, 0], [2, 5], [2, 9]])
  np.testing.assert_allclose(road[:, 3], [2, 4, 4, 4])
  assert static.num_road_segments == 4


def test_route_uses_valid_frames_and_ego_width():
  t = np.arange(91)
  valid = t < 50
  valid[20:25] = False  # a gap is bridged, not sent to (-1, -1)
  sdc = dict(SDC, x=t * 0.5, y=0.0, valid=valid)
  static = build_static(make_scenario([sdc]), RAW)
  route = rectangle_rows(static.route)
  # Straight 24.5 m log -> 3 pieces of 24.5/3 m, width = the SDC's 2.2 m.
  np.testing.assert_allclose(route[:, 2], 2.2)
  np.testing.assert_allclose(route[:, 3], 24.5 / 3, rtol=1e-6)
  np.testing.assert_allclose(route[:, 0], (np.arange(3) + 0.5) * 24.5 / 3,
                             rtol=1e-6)
  np.testing.assert_allclose(route[:, 5], [0, 1, 2])
  path = static.log_path
  assert path.valid.sum() == valid.sum()
  np.testing.assert_allclose(path.arc_length[:valid.sum()],
                             (t[valid] - t[valid][0]) * 0.5)


def test_overflow_keeps_segments_nearest_to_the_logged_path():
  # 120 one-metre edges at growing distance from a log along the x axis;
  # the static holds 96: the 96 nearest survive, in storage order.
  t = np.arange(91)
  sdc = dict(SDC, x=t * 0.1)
  offsets = np.random.default_rng(0).permutation(120) + 1.0
  polylines = [(line([0, y], [1, y]), EDGE, i) for i, y in enumerate(offsets)]
  static = build_static(make_scenario([sdc], polylines, num_points=256), RAW)
  assert static.num_road_segments == 120
  assert static.road.valid.all()
  kept_y = static.road.xy[:, 1]
  np.testing.assert_array_equal(kept_y, offsets[offsets <= 96])


def test_latentdriver_preprocessing_quirks():
  t = np.arange(91)
  valid = t < 80  # the log ends before the last frame
  sdc = dict(SDC, x=t * 0.5 + 0.004, valid=valid)
  scenario = make_scenario([sdc], [
      (line([0, 3], [25, 3], 26), EDGE, 1),
      (line([0, 6], [9, 6], 2), EDGE, 2),    # 2 points: dropped (needs > 2)
      (line([0, 9], [4, 9], 3), EDGE, 3)])   # the last id: skipped
  static = build_static(scenario, LATENTDRIVER)
  road = rectangle_rows(static.road)
  # Only id 1: ceil(2.5) = 3 pieces, ids 0 + (0, 1, 2).
  np.testing.assert_allclose(road[:, 5], [0, 1, 2])
  np.testing.assert_allclose(road[:, 1], 3)
  # The route runs over all 91 frames: the invalid ones sit at (-1, -1), so
  # after x = 39.5 it jumps back to (-1, -1): 4 + ceil(40.51 / 10) = 9
  # pieces, the last centred a tenth of the jump before (-1, -1). Points are
  # rounded to 1 cm (the first starts at 0.00, not 0.004).
  route = rectangle_rows(static.route)
  assert len(route) == 9
  np.testing.assert_allclose(route[-1, :2], [-1 + 4.05, -1 + 0.1], atol=1e-5)
  assert np.isclose(route[0, 0] - route[0, 3] / 2, 0.0, atol=1e-6)


def test_batch_and_bad_input():
  t = np.arange(91)
  scenarios = [make_scenario([dict(SDC, x=t * s)]) for s in (0.1, 0.2)]
  batch = build_static_batch(scenarios, RAW)
  assert batch.road.valid.shape == (2, RAW.max_road_segments)
  assert batch.log_path.xy.shape == (2, 91, 2)
  with pytest.raises(ValueError, match='is_sdc must mark exactly one'):
    build_static(make_scenario([dict(SDC, is_sdc=False)]), RAW)
  with pytest.raises(ValueError, match='log_trajectory.valid'):
    build_static(make_scenario([dict(SDC, valid=False)]), RAW)
  with pytest.raises(ValueError, match='tokenizer.layout'):
    dataclasses.replace(RAW, layout='plant')
