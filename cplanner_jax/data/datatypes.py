"""Scenario pytrees with the fields and conventions of Waymax (`docs/WAYMAX.md`).

Every type is a `flax.struct` dataclass whose leaves share leading batch
dimensions `...` that no function here assumes. Readers build them from NumPy
arrays on the host; the same classes hold `jax.Array`s inside jitted code.

Conventions (identical for real WOMD records and generated scenarios):
  * Invalid trajectory entries hold -1 (floats) / False (valid); derived
    `speed` and `vel_yaw` are -1 where invalid.
  * `yaw` is wrapped to [-pi, pi).
  * `length`, `width`, `height` are the mean over valid frames, constant over
    time (-1 where the object is never valid).
  * Traffic lights are stored lane-major: `[..., L, T]`.
  * `scenario_id` is the id's UTF-8 bytes, zero padded to `SCENARIO_ID_BYTES`,
    so that a batch of scenarios stacks like any other array.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Sequence

import chex
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from cplanner_jax.data import libm

# Time layout of a WOMD scenario: 10 history frames, 1 current, 80 future.
NUM_PAST_FRAMES = 10
NUM_FUTURE_FRAMES = 80
NUM_FRAMES = NUM_PAST_FRAMES + 1 + NUM_FUTURE_FRAMES  # 91
CURRENT_TIME_INDEX = NUM_PAST_FRAMES  # 10
TIME_STEP_SECONDS = 0.1
TIME_STEP_MICROS = 100_000

SCENARIO_ID_BYTES = 32


class ObjectType:
  """WOMD `state/type` values."""

  UNSET = 0
  VEHICLE = 1
  PEDESTRIAN = 2
  CYCLIST = 3
  OTHER = 4
  NAMES = {0: 'unset', 1: 'vehicle', 2: 'pedestrian', 3: 'cyclist', 4: 'other'}


class MapType:
  """WOMD `roadgraph_samples/type` values."""

  LANE_UNDEFINED = 0
  LANE_FREEWAY = 1
  LANE_SURFACE_STREET = 2
  LANE_BIKE_LANE = 3
  ROAD_LINE_UNKNOWN = 5
  ROAD_LINE_BROKEN_SINGLE_WHITE = 6
  ROAD_LINE_SOLID_SINGLE_WHITE = 7
  ROAD_LINE_SOLID_DOUBLE_WHITE = 8
  ROAD_LINE_BROKEN_SINGLE_YELLOW = 9
  ROAD_LINE_BROKEN_DOUBLE_YELLOW = 10
  ROAD_LINE_SOLID_SINGLE_YELLOW = 11
  ROAD_LINE_SOLID_DOUBLE_YELLOW = 12
  ROAD_LINE_PASSING_DOUBLE_YELLOW = 13
  ROAD_EDGE_UNKNOWN = 14
  ROAD_EDGE_BOUNDARY = 15
  ROAD_EDGE_MEDIAN = 16
  STOP_SIGN = 17
  CROSSWALK = 18
  SPEED_BUMP = 19
  # Types 4 and 20+ are unused by WOMD; readers reject them.
  VALID_TYPES = frozenset(list(range(0, 4)) + list(range(5, 20)))
  # "Road edge" in every metric and the tokenizer means these two.
  ROAD_EDGES = (ROAD_EDGE_BOUNDARY, ROAD_EDGE_MEDIAN)
  NAMES = {
      0: 'lane_undefined', 1: 'lane_freeway', 2: 'lane_surface_street',
      3: 'lane_bike_lane', 5: 'road_line_unknown',
      6: 'road_line_broken_single_white', 7: 'road_line_solid_single_white',
      8: 'road_line_solid_double_white', 9: 'road_line_broken_single_yellow',
      10: 'road_line_broken_double_yellow',
      11: 'road_line_solid_single_yellow',
      12: 'road_line_solid_double_yellow',
      13: 'road_line_passing_double_yellow', 14: 'road_edge_unknown',
      15: 'road_edge_boundary', 16: 'road_edge_median', 17: 'stop_sign',
      18: 'crosswalk', 19: 'speed_bump',
  }


class TrafficLightState:
  """WOMD traffic-light signal states."""

  UNKNOWN = 0
  ARROW_STOP = 1
  ARROW_CAUTION = 2
  ARROW_GO = 3
  STOP = 4
  CAUTION = 5
  GO = 6
  FLASHING_STOP = 7
  FLASHING_CAUTION = 8
  NUM_STATES = 9


@dataclasses.dataclass(frozen=True)
class PaddingConfig:
  """Fixed sizes every scenario is padded or truncated to.

  `max_num_roadgraph_points` is 20,000 for WOMD v1.0/v1.1 and 30,000 for the
  v1.2 test split.

  `roadgraph_keep_radius` (metres) applies only to a map with more points
  than `max_num_roadgraph_points`: the readers then keep first the points
  within this distance of the SDC's logged path, then the nearest others
  (`_assemble.select_roadgraph_points`). 80 m holds the planner's 80 x 20 m
  field of view around any pose of the log, whatever its heading.
  """

  # WOMD v1.1's padding: the one place these numbers are written (the
  # configs read them from here).
  max_num_objects: int = 128
  max_num_roadgraph_points: int = 20_000
  num_traffic_lights: int = 16
  num_frames: int = NUM_FRAMES
  roadgraph_keep_radius: float = 80.0

  @classmethod
  def from_section(cls, section: Any) -> 'PaddingConfig':
    """The padding a config section names: its fields that are this
    class's (the training and evaluation configs' `data`, the suite config
    itself), the others at their defaults. The section's other fields
    (paths, formats) are not the padding's, so they are not an error."""
    if isinstance(section, cls):
      return section
    return cls(**{f.name: section[f.name] for f in dataclasses.fields(cls)
                  if f.name in section})


def wrap_yaw(yaw):
  """Wraps angles to [-pi, pi). Works on NumPy and JAX arrays."""
  xnp = jnp if isinstance(yaw, jax.Array) else np
  return (yaw + xnp.pi) % (2 * xnp.pi) - xnp.pi


def _xnp(x):
  return jnp if isinstance(x, jax.Array) else np


@struct.dataclass
class Trajectory:
  """Object states over time, all fields `[..., N, T]`."""

  x: Any
  y: Any
  z: Any
  vel_x: Any
  vel_y: Any
  yaw: Any
  valid: Any  # bool
  timestamp_micros: Any  # int32
  length: Any
  width: Any
  height: Any

  @property
  def shape(self) -> tuple[int, ...]:
    return tuple(self.x.shape)

  @property
  def num_objects(self) -> int:
    return self.shape[-2]

  @property
  def num_timesteps(self) -> int:
    return self.shape[-1]

  @property
  def xy(self):
    """`[..., N, T, 2]`."""
    return _xnp(self.x).stack([self.x, self.y], axis=-1)

  @property
  def xyz(self):
    """`[..., N, T, 3]`."""
    return _xnp(self.x).stack([self.x, self.y, self.z], axis=-1)

  @property
  def vel_xy(self):
    """`[..., N, T, 2]`."""
    return _xnp(self.x).stack([self.vel_x, self.vel_y], axis=-1)

  @property
  def speed(self):
    """`[..., N, T]`, -1 where invalid."""
    xnp = _xnp(self.x)
    speed = xnp.sqrt(self.vel_x**2 + self.vel_y**2)
    return xnp.where(self.valid, speed, -1.0).astype(self.x.dtype)

  @property
  def vel_yaw(self):
    """Heading of the velocity vector `[..., N, T]`, -1 where invalid."""
    xnp = _xnp(self.x)
    # Written into tf.Examples: host arrays take the C library's arctan2,
    # which does not depend on the CPU (see libm).
    arctan2 = libm.arctan2 if xnp is np else jnp.arctan2
    heading = arctan2(self.vel_y, self.vel_x)
    return xnp.where(self.valid, heading, -1.0).astype(self.x.dtype)

  def stack_fields(self, names: Sequence[str]):
    """Stacks the named fields on a new last axis: `[..., N, T, len(names)]`."""
    return _xnp(self.x).stack([getattr(self, n) for n in names], axis=-1)

  def slice_time(self, start: int, size: int = 1) -> 'Trajectory':
    """Static slice of `size` frames from `start` along the time axis."""
    return jax.tree.map(lambda a: a[..., start:start + size], self)

  def dynamic_slice_time(self, start, size: int = 1) -> 'Trajectory':
    """`slice_time` with a traced `start` (inside jit / scan)."""
    return jax.tree.map(
        lambda a: jax.lax.dynamic_slice_in_dim(a, start, size, axis=-1), self)

  @classmethod
  def zeros(cls, shape: tuple[int, ...]) -> 'Trajectory':
    """All-invalid trajectory of `shape == (..., N, T)` filled with -1."""
    f = lambda: np.full(shape, -1.0, np.float32)
    return cls(x=f(), y=f(), z=f(), vel_x=f(), vel_y=f(), yaw=f(),
               valid=np.zeros(shape, bool),
               timestamp_micros=np.full(shape, -1, np.int32),
               length=f(), width=f(), height=f())


@struct.dataclass
class ObjectMetadata:
  """Per-object attributes, all fields `[..., N]`."""

  ids: Any  # int32
  object_types: Any  # int32, ObjectType
  is_sdc: Any  # bool
  is_modeled: Any  # bool
  is_valid: Any  # bool
  objects_of_interest: Any  # bool
  is_controlled: Any  # bool

  @property
  def num_objects(self) -> int:
    return self.ids.shape[-1]


@struct.dataclass
class RoadgraphPoints:
  """Map samples (WOMD: every 0.5 m along each polyline), fields `[..., R]`."""

  x: Any
  y: Any
  z: Any
  dir_x: Any
  dir_y: Any
  dir_z: Any
  types: Any  # int32, MapType
  ids: Any  # int32, polyline id
  valid: Any  # bool

  @property
  def num_points(self) -> int:
    return self.x.shape[-1]

  @property
  def xy(self):
    return _xnp(self.x).stack([self.x, self.y], axis=-1)

  @property
  def dir_xy(self):
    return _xnp(self.x).stack([self.dir_x, self.dir_y], axis=-1)

  @property
  def is_road_edge(self):
    """`[..., R]` bool: valid points of type 15 or 16."""
    return self.valid & ((self.types == MapType.ROAD_EDGE_BOUNDARY) |
                         (self.types == MapType.ROAD_EDGE_MEDIAN))


@struct.dataclass
class TrafficLights:
  """Signal states per controlled lane and frame, fields `[..., L, T]`."""

  x: Any
  y: Any
  z: Any
  state: Any  # int32, TrafficLightState
  lane_ids: Any  # int32
  valid: Any  # bool

  @property
  def num_traffic_lights(self) -> int:
    return self.x.shape[-2]


@struct.dataclass
class Scenario:
  """One logged (or generated) scenario, padded to a `PaddingConfig`.

  Attributes:
    scenario_id: `[..., SCENARIO_ID_BYTES]` uint8, see `encode_scenario_id`.
    log_trajectory: `[..., N, T]`.
    object_metadata: `[..., N]`.
    roadgraph_points: `[..., R]`.
    log_traffic_light: `[..., L, T]`.
  """

  scenario_id: Any
  log_trajectory: Trajectory
  object_metadata: ObjectMetadata
  roadgraph_points: RoadgraphPoints
  log_traffic_light: TrafficLights

  @property
  def batch_shape(self) -> tuple[int, ...]:
    return tuple(self.object_metadata.ids.shape[:-1])

  @property
  def sdc_index(self):
    """`[...]` int: index of the SDC slot (argmax of `is_sdc`)."""
    return _xnp(self.object_metadata.is_sdc).argmax(
        self.object_metadata.is_sdc, axis=-1)

  @property
  def id(self) -> str:
    """The id of an unbatched scenario as a string."""
    return decode_scenario_id(self.scenario_id)


def encode_scenario_id(scenario_id: str | bytes) -> np.ndarray:
  raw = scenario_id.encode() if isinstance(scenario_id, str) else scenario_id
  if len(raw) > SCENARIO_ID_BYTES:
    raise ValueError(
        f'scenario id {raw!r} is longer than {SCENARIO_ID_BYTES} bytes')
  out = np.zeros(SCENARIO_ID_BYTES, np.uint8)
  out[:len(raw)] = np.frombuffer(raw, np.uint8)
  return out


def decode_scenario_id(encoded) -> str:
  raw = np.asarray(encoded, np.uint8)
  if raw.ndim != 1:
    raise ValueError(f'expected one id of shape [{SCENARIO_ID_BYTES}], '
                     f'got shape {raw.shape}')
  return raw.tobytes().rstrip(b'\0').decode()


def stack_scenarios(scenarios: Sequence[Scenario]) -> Scenario:
  """Stacks unbatched scenarios (same padding) into a `[B, ...]` batch."""
  return jax.tree.map(lambda *leaves: np.stack(leaves), *scenarios)


def unstack_scenarios(batch: Scenario) -> list[Scenario]:
  """Inverse of `stack_scenarios` for one leading batch axis."""
  size = batch.batch_shape[0]
  return [jax.tree.map(lambda a, i=i: a[i], batch) for i in range(size)]


def check_scenario(scenario: Scenario) -> None:
  """Asserts consistent shapes and dtypes across all fields (any batch), and
  exactly one SDC per scenario where the values are concrete (under `jit`
  only the shapes can be checked).

  Raises:
    ValueError: a scenario without an SDC or with several: everything
      downstream (reset, tokens, metrics) is relative to one SDC slot.
  """
  batch = scenario.batch_shape
  traj = scenario.log_trajectory
  num_objects, num_frames = traj.shape[-2:]
  chex.assert_shape(jax.tree.leaves(traj), (*batch, num_objects, num_frames))
  chex.assert_shape(jax.tree.leaves(scenario.object_metadata),
                    (*batch, num_objects))
  rg_leaves = jax.tree.leaves(scenario.roadgraph_points)
  chex.assert_equal_shape(rg_leaves)
  chex.assert_shape(rg_leaves[0], (*batch, None))
  tl = scenario.log_traffic_light
  chex.assert_shape(jax.tree.leaves(tl), (*batch, None, num_frames))
  chex.assert_shape(scenario.scenario_id, (*batch, SCENARIO_ID_BYTES))
  chex.assert_type([traj.valid, scenario.roadgraph_points.valid, tl.valid,
                    scenario.object_metadata.is_sdc], bool)
  try:
    num_sdc = np.sum(np.asarray(scenario.object_metadata.is_sdc), axis=-1)
  except jax.errors.TracerArrayConversionError:
    return
  bad = np.flatnonzero(np.reshape(num_sdc, -1) != 1)
  if bad.size:
    ids = np.reshape(np.asarray(scenario.scenario_id),
                     (-1, SCENARIO_ID_BYTES))
    first = int(bad[0])
    raise ValueError(
        f'scenario {decode_scenario_id(ids[first])!r}: field '
        f"'object_metadata.is_sdc' marks {int(np.reshape(num_sdc, -1)[first])}"
        f' objects; expected exactly one SDC ({bad.size} scenario(s) of the '
        'batch are affected)')
