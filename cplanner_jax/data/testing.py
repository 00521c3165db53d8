"""Random but valid scenarios for tests and benchmarks of every layer.

`random_scenario(seed, padding)` is deterministic in `seed` and canonical:
what the readers would produce, so it survives a write/read round trip in
both record formats unchanged (see `writer` module docstring). Objects move
smoothly (consistent positions, velocities and headings at 10 Hz), the SDC
is a vehicle valid in all 91 frames, and the map holds every map type.
"""

from __future__ import annotations

import jax
import numpy as np

from cplanner_jax.data import _assemble
from cplanner_jax.data import datatypes, libm
from cplanner_jax.data.datatypes import MapType, ObjectType, PaddingConfig

SMALL_PADDING = PaddingConfig(max_num_objects=8, max_num_roadgraph_points=500,
                              num_traffic_lights=4)

# (length, width, height) in metres per object type.
_BOX_SIZES = {ObjectType.VEHICLE: (4.6, 2.0, 1.6),
              ObjectType.PEDESTRIAN: (0.7, 0.7, 1.75),
              ObjectType.CYCLIST: (1.9, 0.7, 1.7),
              ObjectType.OTHER: (1.0, 1.0, 1.0)}
_LANE_TYPES = (0, 1, 2, 3)
_ROAD_LINE_TYPES = tuple(range(5, 14))
_ROAD_EDGE_TYPES = (14, 15, 16)


def random_scenario(seed: int, padding: PaddingConfig = SMALL_PADDING,
                    *, num_valid_objects: int | None = None,
                    roadgraph_fill: float = 0.8) -> datatypes.Scenario:
  """A random valid unbatched `Scenario` (NumPy leaves).

  Args:
    seed: the only source of randomness.
    padding: sizes; at least 2 objects and 40 roadgraph points.
    num_valid_objects: object slots in use (default: random, >= 2).
    roadgraph_fill: about this fraction of the roadgraph slots is used.
  """
  rng = np.random.default_rng(seed)
  num_slots, num_frames = padding.max_num_objects, padding.num_frames
  if num_slots < 2 or padding.max_num_roadgraph_points < 40:
    raise ValueError(f'padding too small for a scenario: {padding}')
  if num_valid_objects is None:
    num_valid_objects = int(rng.integers(2, num_slots + 1))
  traj, meta = _objects(rng, num_valid_objects, num_slots, num_frames)
  roadgraph, lane_ids, lane_points = _roadgraph(
      rng, padding.max_num_roadgraph_points, roadgraph_fill)
  lights = _traffic_lights(rng, padding.num_traffic_lights, num_frames,
                           lane_ids, lane_points)
  return datatypes.Scenario(
      scenario_id=datatypes.encode_scenario_id(f'random-{seed:08x}'),
      log_trajectory=traj, object_metadata=meta, roadgraph_points=roadgraph,
      log_traffic_light=lights)


def _objects(rng, num_valid: int, num_slots: int, num_frames: int):
  sdc = int(rng.integers(num_valid))
  types = rng.choice([ObjectType.VEHICLE, ObjectType.PEDESTRIAN,
                      ObjectType.CYCLIST, ObjectType.OTHER], num_valid,
                     p=[0.7, 0.15, 0.1, 0.05])
  types[sdc] = ObjectType.VEHICLE
  dt = datatypes.TIME_STEP_SECONDS
  # Unicycle motion: speed and yaw rate drift slowly, positions integrate.
  speed0 = rng.uniform(0.0, 15.0, num_valid)
  accel = rng.normal(0.0, 0.5, (num_valid, num_frames))
  speed = np.clip(speed0[:, None] + np.cumsum(accel * dt, axis=1), 0.0, 30.0)
  yaw_rate = rng.normal(0.0, 0.05, (num_valid, 1)) + rng.normal(
      0.0, 0.01, (num_valid, num_frames))
  yaw = rng.uniform(-np.pi, np.pi, (num_valid, 1)) + np.cumsum(
      yaw_rate * dt, axis=1)
  vel_x, vel_y = speed * libm.cos(yaw), speed * libm.sin(yaw)
  start = rng.uniform(-60.0, 60.0, (num_valid, 2))
  x = start[:, :1] + np.cumsum(vel_x * dt, axis=1)
  y = start[:, 1:] + np.cumsum(vel_y * dt, axis=1)
  z = rng.normal(0.0, 0.5, (num_valid, 1)) + np.zeros_like(x)
  # Each object is observed over one contiguous window; the SDC always.
  first = rng.integers(0, num_frames, num_valid)
  last = np.minimum(num_frames - 1, first + rng.integers(0, num_frames,
                                                         num_valid))
  full = rng.random(num_valid) < 0.5
  first[full], last[full] = 0, num_frames - 1
  first[sdc], last[sdc] = 0, num_frames - 1
  frames = np.arange(num_frames)
  valid = (frames >= first[:, None]) & (frames <= last[:, None])
  sizes = np.array([_BOX_SIZES[int(t)] for t in types]) * rng.uniform(
      0.85, 1.15, (num_valid, 1))
  base_micros = int(rng.integers(0, 10)) * 1000
  micros = base_micros + frames * datatypes.TIME_STEP_MICROS
  per_frame_size = lambda k: np.repeat(sizes[:, k:k + 1], num_frames, axis=1)
  ids = rng.choice(10_000, num_valid, replace=False)
  modeled = rng.random(num_valid) < 0.3
  interest = rng.random(num_valid) < 0.1
  return _assemble.trajectory_and_metadata(
      x=x, y=y, z=z, vel_x=vel_x, vel_y=vel_y,
      yaw=datatypes.wrap_yaw(yaw).astype(np.float32),
      length=per_frame_size(0).astype(np.float32),
      width=per_frame_size(1).astype(np.float32),
      height=per_frame_size(2).astype(np.float32), valid=valid,
      timestamp_micros=np.broadcast_to(micros, valid.shape), ids=ids,
      object_types=types, is_sdc=np.arange(num_valid) == sdc,
      is_modeled=modeled, is_valid=np.ones(num_valid, bool),
      objects_of_interest=interest, max_num_objects=num_slots,
      type_field='random')


def _polyline(rng, num_points: int) -> np.ndarray:
  """A smooth 0.5 m-spaced `[P, 3]` polyline."""
  heading = rng.uniform(-np.pi, np.pi) + np.cumsum(
      rng.normal(0.0, 0.03, num_points))
  steps = 0.5 * np.stack([libm.cos(heading), libm.sin(heading),
                          rng.normal(0.0, 0.01, num_points)], -1)
  steps[0] = 0.0
  return rng.uniform(-80.0, 80.0, 3) * [1, 1, 0.01] + np.cumsum(steps, axis=0)


def _polygon(rng) -> np.ndarray:
  """A closed rectangle: 4 corners then the first again, `[5, 3]`."""
  center = rng.uniform(-80.0, 80.0, 2)
  half = rng.uniform([1.0, 0.3], [6.0, 3.0])
  angle = rng.uniform(-np.pi, np.pi)
  corners = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1], [1, 1]]) * half
  rot = np.array([[libm.cos(angle), -libm.sin(angle)],
                  [libm.sin(angle), libm.cos(angle)]])
  xy = corners @ rot.T + center
  return np.concatenate([xy, np.full((5, 1), rng.normal(0.0, 0.3))], -1)


def _roadgraph(rng, max_points: int, fill: float):
  budget = int(max_points * fill)
  # Feature kinds in the Scenario converter's priority order, each a share
  # of the point budget, so the map round-trips through both formats.
  plan = [(_LANE_TYPES, 0.45, 'line'), (_ROAD_LINE_TYPES, 0.2, 'line'),
          ((MapType.STOP_SIGN,), 0.01, 'point'),
          ((MapType.CROSSWALK,), 0.03, 'polygon'),
          ((MapType.SPEED_BUMP,), 0.02, 'polygon'),
          (_ROAD_EDGE_TYPES, 0.29, 'line')]
  chunks, types, ids, ends = [], [], [], []
  lane_ids, lane_points = [], []
  next_id, used = int(rng.integers(1, 1000)), 0
  for codes, share, shape in plan:
    kind_budget, kind_used = max(int(budget * share), 5), 0
    while True:
      if shape == 'line':
        points = _polyline(rng, int(rng.integers(4, 40)))
      elif shape == 'polygon':
        points = _polygon(rng)
      else:
        points = _polyline(rng, 1)
      if kind_used and kind_used + len(points) > kind_budget:
        break
      if used + len(points) > max_points:
        break
      code = codes[int(rng.integers(len(codes)))]
      chunks.append(points)
      types.append(np.full(len(points), code))
      ids.append(np.full(len(points), next_id))
      end = np.zeros(len(points), bool)
      end[-1] = True
      ends.append(end)
      if shape == 'line' and codes is _LANE_TYPES:
        lane_ids.append(next_id)
        lane_points.append(points[-1])
      next_id += int(rng.integers(1, 5))
      kind_used += len(points)
      used += len(points)
  xyz = np.concatenate(chunks).astype(np.float32)
  ends = np.concatenate(ends)
  roadgraph = _assemble.roadgraph(
      xyz=xyz, dir_xyz=_assemble.polyline_directions(xyz, ends),
      types=np.concatenate(types), ids=np.concatenate(ids),
      valid=np.ones(len(xyz), bool), max_num_points=max_points,
      type_field='random')
  return roadgraph, lane_ids, lane_points


def _traffic_lights(rng, num_slots: int, num_frames: int, lane_ids,
                    lane_points):
  num_lights = min(len(lane_ids), int(rng.integers(0, num_slots + 1)))
  shape = (num_lights, num_frames)
  lanes = rng.choice(len(lane_ids), num_lights, replace=False)
  # Signal phases: a state held for a random number of frames, then the next.
  cycle = np.array([datatypes.TrafficLightState.GO,
                    datatypes.TrafficLightState.CAUTION,
                    datatypes.TrafficLightState.STOP])
  phase = rng.integers(0, 3, (num_lights, 1)) + (
      np.arange(num_frames) // int(rng.integers(20, 60)))
  state = cycle[phase % 3]
  unknown = rng.random(num_lights) < 0.1
  state[unknown] = datatypes.TrafficLightState.UNKNOWN
  stop_points = np.array([lane_points[i] for i in lanes]).reshape(-1, 3)
  controlled = np.array([lane_ids[i] for i in lanes], np.int64)
  over_time = lambda values: np.repeat(values[:, None], num_frames, axis=1)
  return _assemble.traffic_lights(
      x=over_time(stop_points[:, 0]), y=over_time(stop_points[:, 1]),
      z=over_time(stop_points[:, 2]), state=state,
      lane_ids=over_time(controlled), valid=np.ones(shape, bool),
      num_traffic_lights=num_slots, state_field='random')


def assert_scenarios_equal(actual: datatypes.Scenario,
                           expected: datatypes.Scenario) -> None:
  """Exact equality of every leaf: value, shape and dtype, named on failure."""
  actual_leaves = jax.tree_util.tree_leaves_with_path(actual)
  expected_leaves = jax.tree.leaves(expected)
  if jax.tree.structure(actual) != jax.tree.structure(expected):
    raise AssertionError('scenario tree structures differ')
  for (path, got), want in zip(actual_leaves, expected_leaves):
    name = jax.tree_util.keystr(path)
    got, want = np.asarray(got), np.asarray(want)
    if got.dtype != want.dtype:
      raise AssertionError(f'{name}: dtype {got.dtype} != {want.dtype}')
    np.testing.assert_array_equal(got, want, err_msg=name, strict=True)
