"""WOMD tf.Example features <-> `Scenario` pytree (the layout Waymax reads).

Feature layout (`docs/WAYMAX.md`, "Data"): `state/*` per object slot, split in
`past` (10), `current` (1) and `future` (80) frames, `roadgraph_samples/*`
per map sample, `traffic_light_state/<part>/*` as `[T, L]`, `scenario/id`.
Decoding concatenates the parts to 91 frames, wraps yaw, replaces box sizes
by their mean over valid frames, transposes lights to `[L, T]` and pads or
truncates to a `PaddingConfig` (never dropping the SDC). Metadata:
`is_valid = tracks_to_predict != -1`, `is_modeled = tracks_to_predict == 1`,
`is_sdc = is_sdc == 1`, `objects_of_interest = objects_of_interest == 1`,
`is_controlled = is_sdc`.
"""

from __future__ import annotations

import jax
import numpy as np
from google.protobuf import message as pb_message

from cplanner_jax.data import _assemble
from cplanner_jax.data import datatypes
from cplanner_jax.data import protos
from cplanner_jax.data.errors import ScenarioReadError

PARTS = (('past', datatypes.NUM_PAST_FRAMES), ('current', 1),
         ('future', datatypes.NUM_FUTURE_FRAMES))
_FLOAT, _INT64, _BYTES = 'float_list', 'int64_list', 'bytes_list'
_DTYPES = {_FLOAT: np.float32, _INT64: np.int64}
STATE_OBJECT_FEATURES = {
    'id': _FLOAT, 'type': _FLOAT, 'is_sdc': _INT64,
    'tracks_to_predict': _INT64, 'objects_of_interest': _INT64,
}
STATE_TIME_FEATURES = {
    'x': _FLOAT, 'y': _FLOAT, 'z': _FLOAT, 'bbox_yaw': _FLOAT,
    'length': _FLOAT, 'width': _FLOAT, 'height': _FLOAT,
    'velocity_x': _FLOAT, 'velocity_y': _FLOAT, 'timestamp_micros': _INT64,
    'valid': _INT64,
}
# Written for compatibility with other readers; derived, so never read.
_DERIVED_TIME_FEATURES = {'speed': _FLOAT, 'vel_yaw': _FLOAT}
ROADGRAPH_FEATURES = {'xyz': (_FLOAT, 3), 'dir': (_FLOAT, 3),
                      'type': (_INT64, 1), 'id': (_INT64, 1),
                      'valid': (_INT64, 1)}
TRAFFIC_LIGHT_FEATURES = {'state': _INT64, 'valid': _INT64, 'id': _INT64,
                          'x': _FLOAT, 'y': _FLOAT, 'z': _FLOAT}


def parse(data: bytes):
  try:
    return protos.Example.FromString(data)
  except pb_message.DecodeError as e:
    raise ScenarioReadError('example', f'not a tf.Example: {e}') from e


def looks_like_example(example) -> bool:
  return 'scenario/id' in example.features.feature


class _Features:
  """Typed, shape-checked access to the feature map of one Example."""

  def __init__(self, example):
    self._map = example.features.feature

  def get(self, key: str, kind: str, size: int | None = None,
          shape: str = '') -> np.ndarray:
    if key not in self._map:
      raise ScenarioReadError(key, 'missing feature')
    feature = self._map[key]
    actual = feature.WhichOneof('kind')
    if actual != kind:
      raise ScenarioReadError(key, f'expected a {kind} feature, got '
                              f'{actual or "an empty feature"}')
    values = getattr(feature, kind).value
    if size is not None and len(values) != size:
      raise ScenarioReadError(key, f'expected {size} values {shape}, got '
                              f'{len(values)}')
    if kind == _BYTES:
      return list(values)
    return np.asarray(values, _DTYPES[kind])


def to_scenario(
    data, padding: datatypes.PaddingConfig = datatypes.PaddingConfig()
) -> datatypes.Scenario:
  """A serialized (or parsed) tf.Example -> padded `Scenario` pytree.

  Raises:
    ScenarioReadError: naming the feature at fault (a missing feature, the
      wrong kind or number of values, an unknown object or map type).
  """
  return decode(data, padding)[0]


def decode(
    data, padding: datatypes.PaddingConfig = datatypes.PaddingConfig()
) -> tuple[datatypes.Scenario, _assemble.MapTruncation | None]:
  """`to_scenario`, and what a map cut to the padding kept and dropped
  (None when the map fits)."""
  is_bytes = isinstance(data, (bytes, bytearray, memoryview))
  example = parse(data) if is_bytes else data
  features = _Features(example)
  (raw_id,) = features.get('scenario/id', _BYTES, 1, '(one id)')
  try:
    scenario_id = datatypes.encode_scenario_id(raw_id)
  except ValueError as e:
    raise ScenarioReadError('scenario/id', str(e)) from e
  if padding.num_frames != datatypes.NUM_FRAMES:
    raise ValueError(f'tf.Examples hold {datatypes.NUM_FRAMES} frames, the '
                     f'padding asks for {padding.num_frames}')
  objects = _objects(features, padding.max_num_objects)
  roadgraph, truncation = _roadgraph(
      features, padding, raw_id.decode(errors='replace'),
      _assemble.sdc_path_xy(objects['log_trajectory'],
                            objects['object_metadata']))
  return datatypes.Scenario(
      scenario_id=scenario_id, **objects, roadgraph_points=roadgraph,
      log_traffic_light=_traffic_lights(features, padding.num_traffic_lights)
  ), truncation


def _objects(features: _Features, max_num_objects: int) -> dict:
  ids = features.get('state/id', _FLOAT)
  num_objects = len(ids)
  if not num_objects:
    raise ScenarioReadError('state/id', 'no object slots')
  per_object = {name: features.get(f'state/{name}', kind, num_objects,
                                   f'([{num_objects}] like state/id)')
                for name, kind in STATE_OBJECT_FEATURES.items()}
  per_time = {}
  for name, kind in STATE_TIME_FEATURES.items():
    parts = [features.get(f'state/{part}/{name}', kind, num_objects * frames,
                          f'([{num_objects}, {frames}])').reshape(
                              num_objects, frames)
             for part, frames in PARTS]
    per_time[name] = np.concatenate(parts, axis=1)
  is_valid = per_object['tracks_to_predict'] != -1
  sdc = np.flatnonzero((per_object['is_sdc'] == 1) & is_valid)
  if len(sdc) != 1:
    raise ScenarioReadError('state/is_sdc', (
        f'expected exactly one valid SDC slot, found {len(sdc)}'))
  types = per_object['type']
  if not np.array_equal(types, np.round(types)):
    raise ScenarioReadError('state/type', 'object types must be integers')
  slots = _assemble.select_object_slots(num_objects, int(sdc[0]),
                                        max_num_objects)
  pick = lambda a: a[slots]
  traj, meta = _assemble.trajectory_and_metadata(
      x=pick(per_time['x']), y=pick(per_time['y']), z=pick(per_time['z']),
      vel_x=pick(per_time['velocity_x']), vel_y=pick(per_time['velocity_y']),
      yaw=pick(per_time['bbox_yaw']), length=pick(per_time['length']),
      width=pick(per_time['width']), height=pick(per_time['height']),
      valid=pick(per_time['valid']) == 1,
      timestamp_micros=pick(per_time['timestamp_micros']),
      ids=pick(ids), object_types=pick(types),
      is_sdc=pick(per_object['is_sdc']) == 1,
      is_modeled=pick(per_object['tracks_to_predict']) == 1,
      is_valid=pick(is_valid),
      objects_of_interest=pick(per_object['objects_of_interest']) == 1,
      max_num_objects=max_num_objects, type_field='state/type')
  return dict(log_trajectory=traj, object_metadata=meta)


def _roadgraph(features: _Features, padding: datatypes.PaddingConfig,
               scenario_id: str, sdc_path_xy):
  # A record holds a fixed number of slots (20,000 in WOMD v1.0/v1.1,
  # 30,000 in the v1.2 test split), already cut by the converter; it
  # overflows only a smaller padding, and is then cut as a Scenario proto
  # is, near the SDC's path. Its `dir` is the converter's, of the full map.
  valid = features.get('roadgraph_samples/valid', _INT64)
  num_points = len(valid)
  arrays = {}
  for name, (kind, width) in ROADGRAPH_FEATURES.items():
    values = features.get(f'roadgraph_samples/{name}', kind,
                          num_points * width, f'([{num_points}, {width}])')
    arrays[name] = values.reshape(num_points, width)
  return _assemble.roadgraph_and_truncation(
      xyz=arrays['xyz'], dir_xyz=arrays['dir'], types=arrays['type'][:, 0],
      ids=arrays['id'][:, 0], valid=arrays['valid'][:, 0] == 1,
      max_num_points=padding.max_num_roadgraph_points,
      type_field='roadgraph_samples/type', sdc_path_xy=sdc_path_xy,
      keep_radius=padding.roadgraph_keep_radius, scenario_id=scenario_id)


def _traffic_lights(features: _Features, num_slots: int):
  num_lights = len(features.get('traffic_light_state/current/state', _INT64))
  arrays = {}
  for name, kind in TRAFFIC_LIGHT_FEATURES.items():
    parts = [features.get(f'traffic_light_state/{part}/{name}', kind,
                          frames * num_lights,
                          f'([{frames}, {num_lights}])').reshape(
                              frames, num_lights)
             for part, frames in PARTS]
    arrays[name] = np.concatenate(parts, axis=0).T  # -> [L, T]
  return _assemble.traffic_lights(
      x=arrays['x'], y=arrays['y'], z=arrays['z'], state=arrays['state'],
      lane_ids=arrays['id'], valid=arrays['valid'] == 1,
      num_traffic_lights=num_slots,
      state_field='traffic_light_state/*/state')


# --------------------------------------------------------------- encoding


def encode(scenario: datatypes.Scenario) -> bytes:
  """An unbatched `Scenario` pytree -> serialized tf.Example (deterministic:
  features sorted by key)."""
  return from_scenario(scenario).SerializeToString(deterministic=True)


def from_scenario(scenario: datatypes.Scenario):
  """An unbatched `Scenario` pytree -> `protos.Example` with its padding.

  Every object slot, roadgraph point and light slot is written (the pytree's
  padding becomes the record's); padding slots get -1 as in WOMD.
  `is_controlled` is not part of the format (it reads back as `is_sdc`).
  """
  sc = jax.tree.map(np.asarray, scenario)
  if sc.object_metadata.ids.ndim != 1:
    raise ValueError('expected one unbatched scenario, got batch shape '
                     f'{sc.batch_shape}')
  datatypes.check_scenario(sc)
  traj, meta = sc.log_trajectory, sc.object_metadata
  if traj.num_timesteps != datatypes.NUM_FRAMES:
    raise ValueError(f'tf.Examples hold {datatypes.NUM_FRAMES} frames, the '
                     f'scenario has {traj.num_timesteps}')
  example = protos.Example()
  feature = example.features.feature

  def put(key, kind, values):
    values = np.asarray(values).reshape(-1)
    getattr(feature[key], kind).value.extend(
        values.astype(_DTYPES[kind]).tolist())

  feature['scenario/id'].bytes_list.value.append(
      datatypes.decode_scenario_id(sc.scenario_id).encode())
  flag = lambda mask: np.where(meta.is_valid, mask.astype(np.int64), -1)
  put('state/id', _FLOAT, meta.ids)
  put('state/type', _FLOAT, meta.object_types)
  put('state/is_sdc', _INT64, flag(meta.is_sdc))
  put('state/tracks_to_predict', _INT64, flag(meta.is_modeled))
  put('state/objects_of_interest', _INT64, flag(meta.objects_of_interest))
  valid = traj.valid
  per_frame = lambda values: np.where(valid, values, -1.0)
  columns = {
      'x': traj.x, 'y': traj.y, 'z': traj.z, 'bbox_yaw': traj.yaw,
      'length': per_frame(traj.length), 'width': per_frame(traj.width),
      'height': per_frame(traj.height), 'velocity_x': traj.vel_x,
      'velocity_y': traj.vel_y, 'timestamp_micros': traj.timestamp_micros,
      'valid': valid, 'speed': traj.speed, 'vel_yaw': traj.vel_yaw,
  }
  kinds = {**STATE_TIME_FEATURES, **_DERIVED_TIME_FEATURES}
  rg = sc.roadgraph_points
  tl = sc.log_traffic_light
  tl_columns = {'state': tl.state, 'valid': tl.valid, 'id': tl.lane_ids,
                'x': tl.x, 'y': tl.y, 'z': tl.z}
  frame_micros = _assemble.frame_timestamps(traj)
  start = 0
  for part, frames in PARTS:
    window = slice(start, start + frames)
    for name, values in columns.items():
      put(f'state/{part}/{name}', kinds[name], values[:, window])
    for name, values in tl_columns.items():
      put(f'traffic_light_state/{part}/{name}', TRAFFIC_LIGHT_FEATURES[name],
          values[:, window].T)
    put(f'traffic_light_state/{part}/timestamp_micros', _INT64,
        frame_micros[window])
    start += frames
  put('roadgraph_samples/xyz', _FLOAT, np.stack([rg.x, rg.y, rg.z], -1))
  put('roadgraph_samples/dir', _FLOAT,
      np.stack([rg.dir_x, rg.dir_y, rg.dir_z], -1))
  put('roadgraph_samples/type', _INT64, rg.types)
  put('roadgraph_samples/id', _INT64, rg.ids)
  put('roadgraph_samples/valid', _INT64, rg.valid)
  return example
