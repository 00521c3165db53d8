"""`validate.score` rejects bad scenes for the right reason, and generated
scenes keep the SDC clear of every other box by geometry of their own.

The suite-quality tests (`test_quality.py`) re-score the kept scenes with
the validator that kept them, so they cannot see a validator that never
reports a problem: here it is fed hand-built scenes whose defect is known,
and the generator's output is checked with shapely polygons instead.
"""

import pathlib
import sys

import numpy as np
import pytest
import shapely

from cplanner_jax.data import datatypes
from cplanner_jax.scenarios import families, generate, validate

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'sim'))
import metrics_helpers  # noqa: E402  pylint: disable=g-import-not-at-top
import sim_helpers  # noqa: E402  pylint: disable=g-import-not-at-top

DT = datatypes.TIME_STEP_SECONDS


def _scene(starts, speeds, **kwargs):
  """Objects driving along +x from `starts` on a road [-50, 600] x [-8, 8]
  (its edge a closed counter-clockwise polyline, so the road is inside)."""
  n = len(starts)
  scenario = sim_helpers.straight_line_scenario(
      starts, np.zeros(n), speeds, **kwargs)
  return scenario.replace(
      roadgraph_points=metrics_helpers.rectangle_road(-50, -8, 600, 8))


# The SDC (slot 0) at 10 m/s in the lane y = -4, a car beside it in the lane
# y = +4 (a 6 m gap between their sides) and one 30 m ahead in the SDC's
# lane at the same speed.
_STARTS = [[0.0, -4.0], [0.0, 4.0], [30.0, -4.0]]
_SPEEDS = [10.0, 10.0, 10.0]


def test_a_clean_scene_passes():
  verdict = validate.score(_scene(_STARTS, _SPEEDS))
  assert verdict.ok and verdict.reason == 'ok', verdict
  assert verdict.max_abs_accel < 0.1 and verdict.max_abs_curvature < 1e-3


def test_the_sdc_running_into_a_stopped_car_is_an_overlap():
  # The car ahead stands still: the SDC reaches its rear (30 - 4.5 m) after
  # 2.55 s and drives through it until 3.45 s.
  verdict = validate.score(_scene(_STARTS, [10.0, 10.0, 0.0]))
  assert not verdict.ok and verdict.reason == 'sdc_overlap', verdict
  assert 8 <= verdict.sdc_overlap_frames <= 10, verdict
  assert verdict.sdc_offroad_frames == 0
  assert verdict.infeasible_vehicle_steps == 0


def test_an_overlap_with_a_non_sdc_object_pair_is_not_the_sdcs():
  # Objects 1 and 2 overlap each other all along, the SDC stays clear: the
  # validator scores the SDC's overlaps only.
  verdict = validate.score(_scene([[0.0, -4.0], [0.0, 4.0], [2.0, 4.5]],
                                  _SPEEDS))
  assert verdict.ok, verdict


def test_the_sdc_over_the_road_edge_is_off_road():
  # The SDC's right side (y = -7.5 - 1 m) lies beyond the edge at y = -8.
  verdict = validate.score(_scene([[0.0, -7.5], [0.0, 4.0]], [10.0, 10.0]))
  assert not verdict.ok and verdict.reason == 'sdc_offroad', verdict
  assert verdict.sdc_offroad_frames == datatypes.NUM_FRAMES
  assert verdict.sdc_overlap_frames == 0


def test_an_off_road_object_that_is_not_the_sdc_passes():
  verdict = validate.score(_scene([[0.0, -4.0], [0.0, 7.5]], [10.0, 10.0]))
  assert verdict.ok, verdict


def test_a_vehicle_braking_harder_than_the_limit_is_infeasible():
  # The car beside the SDC brakes at 8 m/s^2 (> MAX_ACCEL = 6) from 20 m/s.
  verdict = validate.score(_scene(_STARTS, [10.0, 20.0, 10.0],
                                  accels=[0.0, -8.0, 0.0]))
  assert not verdict.ok and verdict.reason == 'kinematics', verdict
  assert verdict.max_abs_accel == pytest.approx(8.0, abs=0.1)
  # 20 m/s / 8 m/s^2 = 2.5 s of braking: 25 steps.
  assert 23 <= verdict.infeasible_vehicle_steps <= 25, verdict
  assert verdict.sdc_overlap_frames == verdict.sdc_offroad_frames == 0


def test_braking_within_the_limit_passes():
  verdict = validate.score(_scene(_STARTS, [10.0, 20.0, 10.0],
                                  accels=[0.0, -5.0, 0.0]))
  assert verdict.ok, verdict
  assert verdict.max_abs_accel == pytest.approx(5.0, abs=0.1)


def test_a_turn_tighter_than_the_limit_is_infeasible():
  # The car beside the SDC turns at 0.5 rad/s at 1 m/s: curvature 0.5.
  verdict = validate.score(_scene([[0.0, -4.0], [0.0, 4.0]], [10.0, 1.0],
                                  yaw_rates=[0.0, 0.5]))
  assert not verdict.ok and verdict.reason == 'kinematics', verdict
  assert verdict.max_abs_curvature == pytest.approx(0.5, abs=0.02)
  # Both the validator's own bicycle check and the metric's (the same 0.3
  # limit) see it, every step of the 9 s.
  assert verdict.infeasible_vehicle_steps == datatypes.NUM_FRAMES - 1
  assert verdict.metric_infeasible_steps == datatypes.NUM_FRAMES - 1


def _box_polygon(traj, i, t):
  """shapely polygon of object `i`'s box at frame `t`."""
  x, y, yaw = traj.x[i, t], traj.y[i, t], traj.yaw[i, t]
  half_l, half_w = traj.length[i, t] / 2, traj.width[i, t] / 2
  local = np.array([[half_l, half_w], [-half_l, half_w], [-half_l, -half_w],
                    [half_l, -half_w]])
  rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
  return shapely.Polygon(local @ rot.T + [x, y])


def sdc_gaps(scenario) -> np.ndarray:
  """`[T]` the smallest distance between the SDC's box and any other valid
  object's box per frame (inf where no other object is valid); 0 where
  they touch or overlap, and then minus the overlap area."""
  traj = _as_numpy(scenario.log_trajectory)
  sdc = int(np.argmax(np.asarray(scenario.object_metadata.is_sdc)))
  gaps = np.full(traj.x.shape[1], np.inf)
  for t in range(traj.x.shape[1]):
    if not traj.valid[sdc, t]:
      continue
    mine = _box_polygon(traj, sdc, t)
    for i in np.nonzero(traj.valid[:, t])[0]:
      if i == sdc:
        continue
      other = _box_polygon(traj, i, t)
      area = mine.intersection(other).area
      gap = -area if area > 0 else mine.distance(other)
      gaps[t] = min(gaps[t], gap)
  return gaps


def _as_numpy(traj):
  return datatypes.Trajectory(**{
      f: np.asarray(getattr(traj, f), np.float64 if f != 'valid' else bool)
      for f in ('x', 'y', 'z', 'vel_x', 'vel_y', 'yaw', 'valid',
                'timestamp_micros', 'length', 'width', 'height')})


def test_the_gap_check_sees_the_hand_built_collision():
  gaps = sdc_gaps(_scene(_STARTS, [10.0, 10.0, 0.0]))
  assert (gaps < 0).sum() == 9 and gaps.min() < -5.0
  assert sdc_gaps(_scene(_STARTS, _SPEEDS)).min() == pytest.approx(6.0)


@pytest.fixture(scope='module')
def generated():
  """One generated scene of every family (index 0 of seed 0)."""
  config = generate.load_config()
  return [generate.generate_one(family, 'validation', 0, 0, config)[0]
          for family in families.FAMILIES]


def test_generated_sdcs_keep_clear_of_every_box(generated):
  """The SDC's box never meets another valid box in any frame, by shapely
  polygons over every object (not the validator's separating axes over
  the objects near the SDC); and scenes are close enough for that to mean
  something: some object comes within a few metres."""
  closest = []
  for scenario in generated:
    gaps = sdc_gaps(scenario)
    name = datatypes.decode_scenario_id(scenario.scenario_id)
    assert gaps.min() > 0.0, (name, int(np.argmin(gaps)), gaps.min())
    closest.append(gaps.min())
  print('closest SDC gap per scene (m):', np.round(closest, 2))
  assert np.median(closest) < 2.0
