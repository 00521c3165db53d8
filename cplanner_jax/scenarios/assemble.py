"""Turns a simulated scene into a padded WOMD-layout `Scenario` (NumPy).

Validity mimics perception: an object is valid while it is on the map and
within the scene's view radius of the SDC (holes filled, so each object
appears and disappears at most once); parked cars are valid all along when
in view. The SDC is valid in every frame and always kept in the first
`max_num_objects` slots (slot order is by distance to the SDC at the
current frame).
"""

from __future__ import annotations

import numpy as np

from cplanner_jax.data import _assemble, datatypes, libm
from cplanner_jax.data.datatypes import (CURRENT_TIME_INDEX, MapType,
                                         NUM_FRAMES, ObjectType, PaddingConfig,
                                         TIME_STEP_MICROS)
from cplanner_jax.scenarios import families, polyline, traffic

_TYPES = {'vehicle': ObjectType.VEHICLE, 'pedestrian': ObjectType.PEDESTRIAN,
          'cyclist': ObjectType.CYCLIST}


def rollout_scene(scene: families.Scene) -> traffic.Rollout:
  """Simulates the scene; each lane change starts where its agent is at its
  step, and changes the agent's route from that step on (`simulate`'s
  `route_changes`), so the rollout before it is the one without it. The
  agents keep their changed routes (the log is drawn along them)."""
  agents = scene.agents
  pending = sorted((a.lane_change['step'], i) for i, a in enumerate(agents)
                   if a.lane_change and a.route is not None)
  changes = {}
  # In step order: each start is found in a rollout that has the earlier
  # changes, which the rollout is causal enough to reach only so far.
  for step, i in pending:
    before = (None if 'route' in agents[i].lane_change else
              traffic.simulate(agents, scene.road_map, step + 1,
                               route_changes=changes))
    lc = agents[i].lane_change
    changes[i] = (step, lc['route'] if 'route' in lc else
                  traffic.lane_change_route(agents[i].route, lc['target'],
                                            float(before.s[step, i]),
                                            lc['length']))
  out = traffic.simulate(agents, scene.road_map, families.NUM_STEPS,
                         route_changes=changes)
  for i, (_, route) in changes.items():
    agents[i].route = route
    agents[i].lane_change = None
  return out


def _trajectories(scene, out):
  """`[N, 91]` x, y, yaw, speed, active for every agent."""
  w = families.WARMUP_STEPS
  steps = slice(w, w + NUM_FRAMES)
  n = len(scene.agents)
  x = np.zeros((n, NUM_FRAMES))
  y = np.zeros((n, NUM_FRAMES))
  yaw = np.zeros((n, NUM_FRAMES))
  speed = np.zeros((n, NUM_FRAMES))
  active = np.ones((n, NUM_FRAMES), bool)
  for i, a in enumerate(scene.agents):
    if a.route is None:
      x[i], y[i], yaw[i] = a.xy[0], a.xy[1], a.yaw
      continue
    s = out.s[steps, i]
    xy, h = a.route.at(s)
    x[i], y[i], yaw[i] = xy[:, 0], xy[:, 1], h
    speed[i] = out.v[steps, i]
    active[i] = (s < a.route.length - 0.1) & (s > 0.0)
  return x, y, yaw, speed, active


def _fill_holes(valid):
  """Valid from the first to the last valid frame of each row."""
  idx = np.arange(valid.shape[1])
  any_valid = valid.any(1)
  first = np.where(any_valid, np.argmax(valid, 1), valid.shape[1])
  last = np.where(any_valid, valid.shape[1] - 1 - np.argmax(valid[:, ::-1], 1),
                  -1)
  return (idx[None] >= first[:, None]) & (idx[None] <= last[:, None])


def roadgraph_polylines(road_map):
  """`[(type, id, [P, 2])]` of everything that goes into the roadgraph."""
  polys = []
  next_id = max(road_map.lanes) + 1 if road_map.lanes else 1
  for lane_id in sorted(road_map.lanes):
    lane = road_map.lanes[lane_id]
    if lane.kind != 'walk' and lane.in_map:
      kind = (MapType.LANE_BIKE_LANE if lane.kind == 'bike' else
              MapType.LANE_FREEWAY if lane.freeway else
              MapType.LANE_SURFACE_STREET)
      polys.append((kind, lane_id, lane.xy))
  for kind, xy in list(road_map.lines) + list(road_map.edges):
    polys.append((int(kind), next_id, xy))
    next_id += 1
  for ring in road_map.crosswalks:
    polys.append((MapType.CROSSWALK, next_id, np.concatenate([ring,
                                                              ring[:1]])))
    next_id += 1
  for point in road_map.stop_signs:
    polys.append((MapType.STOP_SIGN, next_id, np.asarray(point)[None]))
    next_id += 1
  return polys


def roadgraph_points(road_map, max_points: int, sdc_path_xy=(),
                     keep_radius: float = PaddingConfig.roadgraph_keep_radius
                     ) -> datatypes.RoadgraphPoints:
  """WOMD roadgraph samples: every 0.5 m, dir = unit vector to the next point.

  A map with more than `max_points` keeps those near the SDC's path
  `sdc_path_xy` (`[V, 2]`), as a real map read is cut
  (`data._assemble.select_roadgraph_points`): WOMD's maps are cut to a
  region around the SDC too."""
  xs, ys, dxs, dys, types, ids = [], [], [], [], [], []
  for kind, pid, xy in roadgraph_polylines(road_map):
    if len(xy) > 1:
      xy = polyline.resample(xy, 0.5)
      d = np.diff(xy, axis=0)
      d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-9)
      d = np.concatenate([d, d[-1:]])
    else:
      d = np.zeros((1, 2))
    xs.append(xy[:, 0])
    ys.append(xy[:, 1])
    dxs.append(d[:, 0])
    dys.append(d[:, 1])
    types.append(np.full(len(xy), kind))
    ids.append(np.full(len(xy), pid))
  cat = lambda v: np.concatenate(v) if v else np.zeros(0)
  x, y, dx, dy, ty, pid = map(cat, (xs, ys, dxs, dys, types, ids))
  if len(x) > max_points:
    if not len(np.asarray(sdc_path_xy)):
      raise ValueError(f'generated map has {len(x)} roadgraph points, more '
                       f'than the padding limit {max_points}, and no SDC path '
                       'to cut it around')
    # Directions stay those of the full map (a cut point keeps pointing
    # at its successor), as in a real map read.
    keep = _assemble.select_roadgraph_points(
        xy=np.stack([x, y], -1), types=ty, ids=pid, sdc_path_xy=sdc_path_xy,
        max_num_points=max_points, keep_radius=keep_radius)
    x, y, dx, dy, ty, pid = (a[keep] for a in (x, y, dx, dy, ty, pid))
  num = len(x)
  pad = max_points - num
  f32 = lambda a, fill: np.concatenate([a, np.full(pad, fill)]).astype(
      np.float32)
  i32 = lambda a, fill: np.concatenate([a, np.full(pad, fill)]).astype(
      np.int32)
  return datatypes.RoadgraphPoints(
      x=f32(x, -1), y=f32(y, -1), z=f32(np.zeros(num), -1), dir_x=f32(dx, -1),
      dir_y=f32(dy, -1), dir_z=f32(np.zeros(num), -1), types=i32(ty, -1),
      ids=i32(pid, -1), valid=np.arange(max_points) < num)


def traffic_lights(road_map, num_lights: int) -> datatypes.TrafficLights:
  w = families.WARMUP_STEPS
  lights = [l for l in road_map.lights
            if road_map.lanes[l.lane_id].kind == 'drive']
  shape = (num_lights, NUM_FRAMES)
  out = dict(x=np.full(shape, -1.0, np.float32),
             y=np.full(shape, -1.0, np.float32),
             z=np.full(shape, -1.0, np.float32),
             state=np.zeros(shape, np.int32),
             lane_ids=np.full(shape, -1, np.int32),
             valid=np.zeros(shape, bool))
  for k, light in enumerate(lights[:num_lights]):
    out['x'][k] = light.xy[0]
    out['y'][k] = light.xy[1]
    out['z'][k] = 0.0
    out['state'][k] = light.states[w:w + NUM_FRAMES]
    out['lane_ids'][k] = light.lane_id
    out['valid'][k] = True
  return datatypes.TrafficLights(**out)


def to_scenario(scene, out, scenario_id: str, rng: np.random.Generator,
                padding: PaddingConfig = PaddingConfig()) -> datatypes.Scenario:
  """Assembles the padded `Scenario` in a random global frame."""
  yaw0 = float(rng.uniform(-np.pi, np.pi))
  shift = rng.uniform(-3000.0, 3000.0, 2)
  x, y, yaw, speed, active = _trajectories(scene, out)
  sdc = scene.sdc
  dist = np.hypot(x - x[sdc], y - y[sdc])
  valid = _fill_holes(active & (dist < scene.view_radius))
  valid[sdc] = True
  if not active[sdc].all():
    raise ValueError('the SDC leaves its route inside the log')
  keep = np.nonzero(valid.any(1))[0]
  order = keep[np.argsort(dist[keep, CURRENT_TIME_INDEX] +
                          np.where(valid[keep, CURRENT_TIME_INDEX], 0, 1e4),
                          kind='stable')]
  order = np.concatenate([[sdc], order[order != sdc]])[:padding.max_num_objects]
  num = len(order)
  n_pad, t = padding.max_num_objects, NUM_FRAMES
  # Rotate into the global frame.
  c, s = libm.cos(yaw0), libm.sin(yaw0)
  gx = c * x - s * y + shift[0]
  gy = s * x + c * y + shift[1]
  gyaw = datatypes.wrap_yaw(yaw + yaw0)
  traj = datatypes.Trajectory.zeros((n_pad, t))
  v = valid[order]
  traj.x[:num] = np.where(v, gx[order], -1)
  traj.y[:num] = np.where(v, gy[order], -1)
  heights = np.array([a.height for a in scene.agents])[order]
  traj.z[:num] = np.where(v, heights[:, None] / 2, -1)
  traj.vel_x[:num] = np.where(v, speed[order] * libm.cos(gyaw[order]), -1)
  traj.vel_y[:num] = np.where(v, speed[order] * libm.sin(gyaw[order]), -1)
  traj.yaw[:num] = np.where(v, gyaw[order], -1)
  traj.valid[:num] = v
  traj.timestamp_micros[:num] = np.where(
      v, np.arange(t)[None] * TIME_STEP_MICROS, -1)
  for name in ('length', 'width', 'height'):
    vals = np.array([getattr(a, name) for a in scene.agents])[order]
    getattr(traj, name)[:num] = np.where(v, vals[:, None], -1)
  kinds = np.array([_TYPES[a.kind] for a in scene.agents])[order]
  ids = np.zeros(n_pad, np.int32)
  ids[:num] = rng.permutation(np.arange(1, 4 * n_pad))[:num]
  types = np.zeros(n_pad, np.int32)
  types[:num] = kinds
  is_sdc = np.zeros(n_pad, bool)
  is_sdc[0] = True
  position = {int(a): k for k, a in enumerate(order)}
  interest = np.zeros(n_pad, bool)
  for i in scene.interest:
    if i in position:
      interest[position[i]] = True
  # Modeled tracks: the SDC, the key actors and the nearest moving objects
  # that are valid over the whole future, at most 8 (WOMD's limit).
  modeled = np.zeros(n_pad, bool)
  candidates = [0] + [position[i] for i in scene.interest if i in position]
  moving = [k for k in range(1, num) if v[k, CURRENT_TIME_INDEX:].all() and
            scene.agents[order[k]].route is not None]
  for k in candidates + moving:
    if modeled.sum() >= 8:
      break
    if v[k, CURRENT_TIME_INDEX]:
      modeled[k] = True
  meta = datatypes.ObjectMetadata(
      ids=ids, object_types=types, is_sdc=is_sdc, is_modeled=modeled,
      is_valid=np.arange(n_pad) < num, objects_of_interest=interest,
      is_controlled=np.zeros(n_pad, bool))
  road_map = scene.road_map.transform(yaw0, shift)
  rg = roadgraph_points(road_map, padding.max_num_roadgraph_points,
                        sdc_path_xy=np.stack([gx[sdc], gy[sdc]], -1),
                        keep_radius=padding.roadgraph_keep_radius)
  tl = traffic_lights(road_map, padding.num_traffic_lights)
  return datatypes.Scenario(
      scenario_id=datatypes.encode_scenario_id(scenario_id),
      log_trajectory=traj, object_metadata=meta, roadgraph_points=rg,
      log_traffic_light=tl)
