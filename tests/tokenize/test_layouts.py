"""The 'latentdriver' layout's harness details vs the default layout (issue
11 item 7): RDP distance, float32 rounding of coordinates, unwrapped yaw."""

import numpy as np
import pytest

from cplanner_jax.data.datatypes import MapType
from cplanner_jax.tokenize import TokenizerConfig
from cplanner_jax.tokenize import build_static
from cplanner_jax.tokenize import slots
from cplanner_jax.tokenize import rdp as rdp_lib
from cplanner_jax.tokenize import static as static_lib
from tokenize_helpers import LATENTDRIVER
from tokenize_helpers import RAW
from tokenize_helpers import line
from tokenize_helpers import make_scenario
from tokenize_helpers import rectangle_rows
from tokenize_helpers import observe
from tokenize_helpers import read_first_scenario

EDGE = MapType.ROAD_EDGE_BOUNDARY
SDC = dict(x=0.0, y=0.0, yaw=0.0, is_sdc=True, width=2.2)
# The harness skips the last roadgraph id: each scene ends with this one.
LAST_ID = (line([0, 30], [1, 30], 3), EDGE, 99)


def test_rdp_distance_differs_between_layouts():
  # (4, 0.4) lies beyond the end (3, 0) of the chord from (0, 0): 1.08 m
  # from the segment (> 0.5, kept by the default layout), 0.4 m from the
  # line y = 0 (< 0.5, dropped by the harness's classic Douglas-Peucker).
  scenario = make_scenario([SDC], [
      (np.array([[0., 0.], [4., 0.4], [3., 0.]]), EDGE, 1), LAST_ID])
  default = rectangle_rows(build_static(scenario, RAW).road)
  np.testing.assert_allclose(default, [
      [2, 0.2, 0.5, np.hypot(4, 0.4), np.arctan2(0.4, 4), 0],
      [3.5, 0.2, 0.5, np.hypot(1, 0.4), np.arctan2(-0.4, -1), 1],
      [0.5, 30, 0.5, 1, 0, 0]], atol=1e-6)
  latentdriver = rectangle_rows(build_static(scenario, LATENTDRIVER).road)
  np.testing.assert_allclose(latentdriver, [[1.5, 0, 0.5, 3, 0, 0]],
                             atol=1e-6)


def test_latentdriver_rounds_in_float32():
  # float32(1.015) = 1.01499999; times 100 in float32 is exactly 101.5,
  # which rounds half to even to 102, so 1.02; in float64 the product is
  # 101.4999986 and rounds to 1.01. Likewise float32(2.675) -> 2.68 (2.67
  # in float64). Both on a road edge and on the SDC's log (the route).
  for value, f32, f64 in ((1.015, 1.02, 1.01), (2.675, 2.68, 2.67)):
    assert np.round(np.float32([value]), 2)[0] == np.float32(f32)
    assert np.round(np.float64(np.float32(value)), 2) == f64
  t = np.arange(91)
  sdc = dict(SDC, x=np.full(91, 1.015), y=t * 0.5)
  scenario = make_scenario([sdc], [
      (line([1.015, 0], [1.015, 4], 3), EDGE, 1),   # x = 1.015, along +y
      (line([0, 2.675], [4, 2.675], 3), EDGE, 2),   # y = 2.675, along +x
      LAST_ID])
  road = build_static(scenario, LATENTDRIVER).road
  # Constant coordinates survive the midpoint exactly: compare bits.
  assert road.xy[0, 0] == np.float32(1.02)
  assert road.xy[1, 1] == np.float32(2.68)
  route = build_static(scenario, LATENTDRIVER).route
  assert np.all(route.xy[route.valid, 0] == np.float32(1.02))
  # The default layout does not round.
  road = build_static(scenario, RAW).road
  assert road.xy[0, 0] == np.float32(1.015)
  assert road.xy[1, 1] == np.float32(2.675)
  route = build_static(scenario, RAW).route
  assert np.all(route.xy[route.valid, 0] == np.float32(1.015))


def test_object_yaw_unwrapped_in_latentdriver_only():
  # Ego heading 170 deg, an object 5 m ahead heading -175 deg (both stored
  # in [-pi, pi)). The harness feeds the object's yaw - ego yaw of the
  # stored values, times 180 / pi: -175 - 170 = -345 deg. The default layout
  # wraps it: 15 deg.
  ego_yaw, object_yaw = np.radians(170.0), np.radians(-175.0)
  ahead = 5 * np.array([np.cos(ego_yaw), np.sin(ego_yaw)])
  objects = [dict(SDC, yaw=ego_yaw),
             dict(x=ahead[0], y=ahead[1], yaw=object_yaw)]
  obs, _, _ = observe(make_scenario(objects), LATENTDRIVER)
  row = obs.tokens[slots(LATENTDRIVER)['objects']][1]
  # [type, x, y, width, length, yaw (deg), speed]
  np.testing.assert_allclose(row[:3], [2, 5, 0], atol=1e-4)
  np.testing.assert_allclose(row[5], -345.0, atol=1e-3)
  obs, _, _ = observe(make_scenario(objects), RAW)
  row = obs.tokens[slots(RAW)['neighbours']][0]
  np.testing.assert_allclose(row[:2], [5, 0], atol=1e-4)
  np.testing.assert_allclose(row[4], np.radians(15.0), atol=1e-5)


@pytest.mark.womd
def test_real_record_harness_rdp(womd_example_path):
  """The issue's numbers on the real record: 511 stored road rectangles
  (510 with the segment distance); the distance changes the kept vertices
  of 6 road polylines, 4 of them keep a different number of vertices (the
  other 2 swap vertices at equal count)."""
  scenario = read_first_scenario(womd_example_path)
  config = TokenizerConfig.for_layout('latentdriver')
  assert int(build_static(scenario, config).num_road_segments) == 511
  polylines = static_lib._road_polylines(scenario.roadgraph_points,
                                         latentdriver=True)
  rectangles, changed, count_changed = {}, 0, 0
  for distance in ('line', 'segment'):
    rectangles[distance] = sum(
        len(static_lib._segments_to_rectangles(
            rdp_lib.rdp(points, config.rdp_epsilon, distance),
            config.road_width, config.max_segment_length, True)[1])
        for points in polylines)
  for points in polylines:
    line_keep = rdp_lib.rdp_keep_mask(points, config.rdp_epsilon, 'line')
    segment_keep = rdp_lib.rdp_keep_mask(points, config.rdp_epsilon)
    changed += not np.array_equal(line_keep, segment_keep)
    count_changed += line_keep.sum() != segment_keep.sum()
  assert rectangles == {'line': 511, 'segment': 510}
  assert (changed, count_changed) == (6, 4)
