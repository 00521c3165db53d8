"""The realism statistics on hand-built scenes with known answers."""

import types

import numpy as np
import pytest

from cplanner_jax.data.datatypes import CURRENT_TIME_INDEX, MapType
from cplanner_jax.scenarios import statistics

T = 91


def _boxes(x, y, yaw, length=4.0, width=2.0):
  x, y, yaw = (np.asarray(a, np.float64) for a in (x, y, yaw))
  return statistics.box_corners(x, y, yaw, np.full_like(x, length),
                                np.full_like(x, width))


def test_gap_between_boxes_side_by_side_end_to_end_and_rotated():
  a = _boxes([0.0], [0.0], [0.0])
  # Beside: centres 2.5 m apart across, widths 2 -> 0.5 m.
  assert statistics.box_gap(a, _boxes([0.0], [2.5], [0.0]))[0] == (
      pytest.approx(0.5))
  # Nose to tail: 4.3 m apart, lengths 4 -> 0.3 m.
  assert statistics.box_gap(a, _boxes([4.3], [0.0], [0.0]))[0] == (
      pytest.approx(0.3))
  # A box turned 45 degrees, its corner pointing at the first one's side.
  corner = np.sqrt(2.0 ** 2 + 1.0 ** 2)  # half-diagonal of 4 x 2
  theta = np.arctan2(1.0, 2.0)  # the diagonal's angle in the box
  b = _boxes([0.0], [1.0 + 0.7 + corner], [np.pi / 2 - theta])
  assert statistics.box_gap(a, b)[0] == pytest.approx(0.7, abs=1e-9)
  # Overlapping boxes have gap 0, also when no corner lies in the other.
  cross = _boxes([0.0], [0.0], [np.pi / 2], length=6.0, width=1.0)
  assert statistics.box_gap(a, cross)[0] == 0.0


def _scene(speed, types_map=(), is_sdc=None, x=None, y=None, valid=None):
  n = 1 if x is None else len(x)
  traj = types.SimpleNamespace(
      x=np.zeros((n, T)) if x is None else np.asarray(x, float),
      y=np.zeros((n, T)) if y is None else np.asarray(y, float),
      yaw=np.zeros((n, T)), vel_x=np.tile(speed, (n, 1)),
      vel_y=np.zeros((n, T)), length=np.full((n, T), 4.0),
      width=np.full((n, T), 2.0),
      valid=np.ones((n, T), bool) if valid is None else valid)
  meta = types.SimpleNamespace(
      is_sdc=np.eye(1, n, 0, dtype=bool)[0] if is_sdc is None else is_sdc,
      object_types=np.ones(n, np.int32))
  px, py, pt, pid = [], [], [], []
  for k, (kind, xs, yv) in enumerate(types_map):
    px += list(xs)
    py += [yv] * len(xs)
    pt += [kind] * len(xs)
    pid += [k] * len(xs)
  rg = types.SimpleNamespace(x=np.asarray(px, float), y=np.asarray(py, float),
                             types=np.asarray(pt, np.int32),
                             ids=np.asarray(pid, np.int32),
                             valid=np.ones(len(px), bool))
  return types.SimpleNamespace(log_trajectory=traj, object_metadata=meta,
                               roadgraph_points=rg)


def test_kinematics_of_a_constant_acceleration_then_cruise():
  t = np.arange(T) * 0.1
  speed = np.minimum(2.0 * t, 10.0)  # 2 m/s^2 for 5 s, then 10 m/s
  stats = statistics.sdc_kinematics(_scene(speed))
  assert stats['sdc_speed_current'] == pytest.approx(2.0 * 1.0)
  assert stats['sdc_stopped_current'] == 0.0
  assert stats['sdc_peak_accel'] == pytest.approx(2.0, abs=1e-6)
  # The corner at 5 s is spread over the smoothing windows: 2 m/s^2 lost
  # over about 0.5 s -> |jerk| near 4 m/s^3, far from the raw 20.
  assert 2.0 < stats['sdc_peak_jerk'] < 6.0
  stopped = statistics.sdc_kinematics(_scene(np.zeros(T)))
  assert stopped['sdc_stopped_current'] == 1.0
  assert stopped['sdc_peak_accel'] == 0.0


def test_map_contents_count_only_what_lies_within_the_radius():
  xs = np.arange(-100.0, 100.5, 0.5)
  scene = _scene(np.zeros(T), types_map=(
      (MapType.LANE_SURFACE_STREET, xs, 0.0),
      (MapType.LANE_BIKE_LANE, xs, 3.0),
      (MapType.ROAD_EDGE_BOUNDARY, xs, 6.0),
      (MapType.CROSSWALK, [10.0, 12.0], 0.0),
      (MapType.STOP_SIGN, [80.0], 0.0),
      (MapType.LANE_SURFACE_STREET, xs, 70.0)))  # out of the radius
  stats = statistics.map_contents(scene)
  assert stats['lane_polylines'] == 2
  bike = 2 * np.sqrt(50.0 ** 2 - 3.0 ** 2)
  street = 100.0
  assert stats['lane_m'] == pytest.approx(street + bike, abs=1.0)
  assert stats['lane_share_bike'] == pytest.approx(
      bike / (street + bike), abs=0.01)
  assert stats['lane_share_freeway'] == 0.0
  assert stats['road_edge_m'] == pytest.approx(
      2 * np.sqrt(50.0 ** 2 - 6.0 ** 2), abs=1.0)
  assert stats['has_crosswalk'] == 1.0 and stats['has_stop_sign'] == 0.0


def test_spacing_of_three_vehicles_ignores_the_invalid_one():
  x = np.tile(np.array([[0.0], [4.5], [0.0]]), (1, T))
  y = np.tile(np.array([[0.0], [0.0], [2.1]]), (1, T))
  valid = np.ones((3, T), bool)
  valid[2, CURRENT_TIME_INDEX] = False
  stats = statistics.object_spacing(_scene(np.zeros(T), x=x, y=y,
                                           valid=valid))
  assert stats['min_vehicle_gap'] == pytest.approx(0.5)
  assert stats['nearest_object'] == pytest.approx(4.5)


def test_object_counts_and_type_shares():
  valid = np.zeros((4, T), bool)
  valid[:3, 5:] = True
  valid[1, CURRENT_TIME_INDEX] = False
  scene = _scene(np.zeros(T), x=np.zeros((4, T)), y=np.zeros((4, T)),
                 valid=valid)
  scene.object_metadata.object_types = np.array([1, 2, 1, 3], np.int32)
  stats = statistics.object_counts(scene)
  assert stats['objects'] == 3 and stats['valid_current'] == 2
  assert stats['vehicle_share'] == pytest.approx(2 / 3)
  assert stats['pedestrian_share'] == pytest.approx(1 / 3)
  assert stats['cyclist_share'] == 0.0
