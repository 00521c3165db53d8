"""Hand-built scenarios and shared jitted functions for the tokenizer tests.

Imported by name (`import tokenize_helpers`): pytest puts this folder on
`sys.path`. The folder has no `__init__.py` on purpose: as a package named
`tokenize` it would shadow the standard library module.
"""

from __future__ import annotations

import jax
import numpy as np

from cplanner_jax.data import datatypes
from cplanner_jax.data import reader
from cplanner_jax.sim import env
from cplanner_jax.tokenize import TokenizerConfig
from cplanner_jax.tokenize import build_static
from cplanner_jax.tokenize import tokenize

NUM_FRAMES = datatypes.NUM_FRAMES


def _per_frame(value, dtype):
  out = np.broadcast_to(np.asarray(value, dtype), (NUM_FRAMES,))
  return out.copy()


def make_scenario(objects, polylines=(), *, num_objects: int = 8,
                  num_points: int = 512) -> datatypes.Scenario:
  """An unbatched scenario from a few hand-written objects and polylines.

  Args:
    objects: dicts with `x, y, yaw` (scalar or `[91]`), optional `vel_x,
      vel_y, length (4.5), width (2.0), valid (True; scalar or [91]),
      type (vehicle), is_sdc (False)`. Unlisted slots are invalid.
    polylines: `(xy [P, 2], map_type, polyline_id)` triples, stored in order;
      an optional 4th entry is a `[P]` validity mask.
  """
  traj = datatypes.Trajectory.zeros((num_objects, NUM_FRAMES))
  fields = {name: np.array(getattr(traj, name)) for name in
            ('x', 'y', 'z', 'vel_x', 'vel_y', 'yaw', 'valid',
             'timestamp_micros', 'length', 'width', 'height')}
  meta = {name: np.zeros(num_objects, dtype) for name, dtype in
          (('ids', np.int32), ('object_types', np.int32), ('is_sdc', bool),
           ('is_modeled', bool), ('is_valid', bool),
           ('objects_of_interest', bool), ('is_controlled', bool))}
  for i, obj in enumerate(objects):
    valid = _per_frame(obj.get('valid', True), bool)
    for name in ('x', 'y', 'yaw', 'vel_x', 'vel_y'):
      fields[name][i] = np.where(valid, _per_frame(obj.get(name, 0.0),
                                                   np.float32), -1)
    fields['z'][i] = np.where(valid, 0.0, -1)
    for name, default in (('length', 4.5), ('width', 2.0), ('height', 1.5)):
      fields[name][i] = obj.get(name, default)
    fields['valid'][i] = valid
    fields['timestamp_micros'][i] = np.arange(NUM_FRAMES) * 100_000
    meta['ids'][i] = i
    meta['object_types'][i] = obj.get('type', datatypes.ObjectType.VEHICLE)
    meta['is_sdc'][i] = obj.get('is_sdc', False)
    meta['is_valid'][i] = True
  rg = {name: np.full(num_points, -1, np.float32) for name in
        ('x', 'y', 'z', 'dir_x', 'dir_y', 'dir_z')}
  rg_types = np.full(num_points, -1, np.int32)
  rg_ids = np.full(num_points, -1, np.int32)
  rg_valid = np.zeros(num_points, bool)
  start = 0
  for polyline in polylines:
    xy, map_type, polyline_id = polyline[:3]
    xy = np.asarray(xy, np.float32)
    end = start + len(xy)
    if end > num_points:
      raise ValueError('make_scenario: more roadgraph points than num_points')
    rg['x'][start:end], rg['y'][start:end] = xy[:, 0], xy[:, 1]
    rg['z'][start:end] = 0
    rg_types[start:end] = map_type
    rg_ids[start:end] = polyline_id
    rg_valid[start:end] = polyline[3] if len(polyline) > 3 else True
    start = end
  num_lights = 4
  lights = datatypes.TrafficLights(
      x=np.zeros((num_lights, NUM_FRAMES), np.float32),
      y=np.zeros((num_lights, NUM_FRAMES), np.float32),
      z=np.zeros((num_lights, NUM_FRAMES), np.float32),
      state=np.zeros((num_lights, NUM_FRAMES), np.int32),
      lane_ids=np.full((num_lights, NUM_FRAMES), -1, np.int32),
      valid=np.zeros((num_lights, NUM_FRAMES), bool))
  return datatypes.Scenario(
      scenario_id=datatypes.encode_scenario_id('tokenize-test'),
      log_trajectory=datatypes.Trajectory(**fields),
      object_metadata=datatypes.ObjectMetadata(**meta),
      roadgraph_points=datatypes.RoadgraphPoints(
          **rg, types=rg_types, ids=rg_ids, valid=rg_valid),
      log_traffic_light=lights)


# Small static padding keeps the hand tests' compiles cheap; one jitted
# function (and so one compile per layout) serves every test.
RAW = TokenizerConfig(normalize=False, max_road_segments=96,
                      max_route_segments=32)
LATENTDRIVER = TokenizerConfig.for_layout('latentdriver', max_road_segments=96,
                                          max_route_segments=32)
jit_tokenize = jax.jit(tokenize, static_argnames='config')


def observe(scenario, config=RAW, *, state=None):
  """`(observation as NumPy, static, state)` at frame 10 of `scenario`."""
  static = build_static(scenario, config)
  state = env.reset(scenario) if state is None else state
  obs = jit_tokenize(state, static, config=config)
  return jax.tree.map(np.asarray, obs), static, state


def line(start, end, num: int = 2):
  """`[num, 2]` points evenly from `start` to `end`."""
  return np.linspace(np.asarray(start, float), np.asarray(end, float), num)


def read_first_scenario(path) -> datatypes.Scenario:
  """The first scenario of a real record."""
  return next(iter(reader.read_scenarios(str(path))))


def rectangle_rows(rectangles) -> np.ndarray:
  """`[K, 6]` valid rows of static rectangles: x, y, w, h, yaw (rad), id."""
  valid = np.asarray(rectangles.valid)
  return np.concatenate([
      np.asarray(rectangles.xy)[valid],
      np.stack([np.asarray(getattr(rectangles, f))[valid] for f in
                ('width', 'length', 'yaw', 'ids')], -1)], -1)
