"""Statistics that compare generated scenes with real WOMD ones.

Each function reads one `datatypes.Scenario` (numpy or jax arrays; generated
or real, read through the same reader) and returns plain floats, so that the
suite's realism is measured on exactly what training sees.

Definitions (the rows of `benchmarks/suite_statistics.py`):
  * Objects valid in any frame, valid at the current frame, and the shares
    of vehicles, pedestrians and cyclists among them.
  * SDC speed at the current frame (10); "stopped" is below `STOPPED_SPEED`.
  * SDC peak |accel| and |jerk|: the speed, then its derivative, each
    smoothed by a centred `SMOOTH_FRAMES` (0.5 s) mean, over the SDC's
    longest run of valid frames. Smoothing keeps one noisy real frame from
    setting the peak.
  * Lane polylines and lane-centre metres within `RADIUS` m of the SDC at the
    current frame (lane types 1-3); road-edge metres (types 15, 16) the same
    way. A segment counts when both its points lie inside.
  * Lane-type shares of those lane metres; whether a stop sign (17) or a
    crosswalk (18) lies within the radius.
  * The smallest gap between two vehicle boxes valid at the current frame
    (0 when they overlap), and the distance between the SDC's centre and the
    nearest other valid object's centre.
"""

from __future__ import annotations

import numpy as np

from cplanner_jax.data import datatypes, libm
from cplanner_jax.data.datatypes import CURRENT_TIME_INDEX, MapType

DT = 0.1
RADIUS = 50.0
SMOOTH_FRAMES = 5
STOPPED_SPEED = 0.5
LANE_TYPES = {'freeway': MapType.LANE_FREEWAY,
              'surface': MapType.LANE_SURFACE_STREET,
              'bike': MapType.LANE_BIKE_LANE}


def _np(x):
  return np.asarray(x)


def _sdc_index(scenario) -> int:
  return int(np.argmax(_np(scenario.object_metadata.is_sdc)))


def _longest_valid_run(valid: np.ndarray) -> slice:
  best, start, best_slice = 0, None, slice(0, 0)
  for t, v in enumerate(list(valid) + [False]):
    if v and start is None:
      start = t
    elif not v and start is not None:
      if t - start > best:
        best, best_slice = t - start, slice(start, t)
      start = None
  return best_slice


def _smooth(x: np.ndarray) -> np.ndarray:
  """Centred moving mean over `SMOOTH_FRAMES`, shrinking at the ends."""
  if len(x) < SMOOTH_FRAMES:
    return x
  kernel = np.ones(SMOOTH_FRAMES)
  total = np.convolve(x, kernel, mode='same')
  count = np.convolve(np.ones_like(x), kernel, mode='same')
  return total / count


def sdc_kinematics(scenario) -> dict:
  traj = scenario.log_trajectory
  sdc = _sdc_index(scenario)
  speed = np.hypot(_np(traj.vel_x)[sdc], _np(traj.vel_y)[sdc])
  run = _longest_valid_run(_np(traj.valid)[sdc])
  v = _smooth(speed[run].astype(np.float64))
  accel = _smooth(np.diff(v) / DT) if len(v) > 1 else np.zeros(1)
  jerk = np.diff(accel) / DT if len(accel) > 1 else np.zeros(1)
  now = float(speed[CURRENT_TIME_INDEX])
  return {'sdc_speed_current': now,
          'sdc_stopped_current': float(now < STOPPED_SPEED),
          'sdc_peak_accel': float(np.abs(accel).max()),
          'sdc_peak_jerk': float(np.abs(jerk).max())}


def _inside_segments(rg, centre, types):
  """(ids, segment lengths) of consecutive same-polyline points of `types`
  that both lie within `RADIUS` of `centre`."""
  x, y = _np(rg.x).astype(np.float64), _np(rg.y).astype(np.float64)
  keep = _np(rg.valid) & np.isin(_np(rg.types), types)
  keep &= np.hypot(x - centre[0], y - centre[1]) <= RADIUS
  ids = _np(rg.ids)
  pair = keep[1:] & keep[:-1] & (ids[1:] == ids[:-1])
  length = np.hypot(np.diff(x), np.diff(y))
  return ids[:-1][pair], length[pair], ids[keep]


def map_contents(scenario) -> dict:
  traj = scenario.log_trajectory
  sdc = _sdc_index(scenario)
  centre = (float(_np(traj.x)[sdc, CURRENT_TIME_INDEX]),
            float(_np(traj.y)[sdc, CURRENT_TIME_INDEX]))
  rg = scenario.roadgraph_points
  _, lane_m, lane_ids = _inside_segments(rg, centre,
                                         list(LANE_TYPES.values()))
  _, edge_m, _ = _inside_segments(rg, centre, list(MapType.ROAD_EDGES))
  out = {'lane_polylines': float(len(np.unique(lane_ids))),
         'lane_m': float(lane_m.sum()),
         'road_edge_m': float(edge_m.sum())}
  total = max(out['lane_m'], 1e-9)
  for name, t in LANE_TYPES.items():
    _, m, _ = _inside_segments(rg, centre, [t])
    out[f'lane_share_{name}'] = float(m.sum() / total)
  for name, t in (('stop_sign', MapType.STOP_SIGN),
                  ('crosswalk', MapType.CROSSWALK)):
    _, _, pts = _inside_segments(rg, centre, [t])
    out[f'has_{name}'] = float(len(pts) > 0)
  return out


def box_corners(x, y, yaw, length, width) -> np.ndarray:
  """`[..., 4, 2]` corners, counter-clockwise."""
  c, s = libm.cos(yaw), libm.sin(yaw)
  u = np.stack([c, s], -1)[..., None, :] * (
      np.array([1, -1, -1, 1])[:, None] * (length / 2)[..., None, None])
  n = np.stack([-s, c], -1)[..., None, :] * (
      np.array([1, 1, -1, -1])[:, None] * (width / 2)[..., None, None])
  return np.stack([x, y], -1)[..., None, :] + u + n


def _point_segment_distance(p, a, b):
  """`[...]` distance from points `p` to segments `a`-`b` (broadcast)."""
  ab = b - a
  t = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1),
                                                     1e-12), 0.0, 1.0)
  return np.linalg.norm(p - (a + t[..., None] * ab), axis=-1)


def _overlap(ca, cb) -> np.ndarray:
  """Separating-axis test of convex quads `[..., 4, 2]`."""
  separated = np.zeros(ca.shape[:-2], bool)
  for poly in (ca, cb):
    edge = np.roll(poly, -1, axis=-2) - poly
    normal = np.stack([-edge[..., 1], edge[..., 0]], -1)  # [..., 4, 2]
    pa = np.einsum('...kd,...jd->...kj', normal, ca)
    pb = np.einsum('...kd,...jd->...kj', normal, cb)
    separated |= np.any((pa.max(-1) < pb.min(-1)) |
                        (pb.max(-1) < pa.min(-1)), -1)
  return ~separated


def box_gap(ca, cb) -> np.ndarray:
  """`[...]` distance between convex quads `ca`, `cb` `[..., 4, 2]`; 0 where
  they overlap."""
  ea, eb = np.roll(ca, -1, axis=-2), np.roll(cb, -1, axis=-2)
  d_ab = _point_segment_distance(ca[..., :, None, :], cb[..., None, :, :],
                                 eb[..., None, :, :])
  d_ba = _point_segment_distance(cb[..., :, None, :], ca[..., None, :, :],
                                 ea[..., None, :, :])
  gap = np.minimum(d_ab.min((-1, -2)), d_ba.min((-1, -2)))
  return np.where(_overlap(ca, cb), 0.0, gap)


def object_spacing(scenario) -> dict:
  traj = scenario.log_trajectory
  t = CURRENT_TIME_INDEX
  valid = _np(traj.valid)[:, t]
  types = _np(scenario.object_metadata.object_types)
  sdc = _sdc_index(scenario)
  x, y = _np(traj.x)[:, t], _np(traj.y)[:, t]
  corners = box_corners(x, y, _np(traj.yaw)[:, t], _np(traj.length)[:, t],
                        _np(traj.width)[:, t]).astype(np.float64)
  vehicles = np.nonzero(valid & (types == datatypes.ObjectType.VEHICLE))[0]
  out = {'min_vehicle_gap': float('nan'), 'nearest_object': float('nan')}
  if len(vehicles) > 1:
    i, j = np.triu_indices(len(vehicles), 1)
    gaps = box_gap(corners[vehicles[i]], corners[vehicles[j]])
    out['min_vehicle_gap'] = float(gaps.min())
  others = np.nonzero(valid & (np.arange(len(valid)) != sdc))[0]
  if len(others):
    out['nearest_object'] = float(np.hypot(x[others] - x[sdc],
                                           y[others] - y[sdc]).min())
  return out


def object_counts(scenario) -> dict:
  valid = _np(scenario.log_trajectory.valid)
  present = valid.any(1)
  types = _np(scenario.object_metadata.object_types)[present]
  shares = {f'{name}_share': float((types == t).mean()) if len(types) else 0.0
            for name, t in (('vehicle', datatypes.ObjectType.VEHICLE),
                            ('pedestrian', datatypes.ObjectType.PEDESTRIAN),
                            ('cyclist', datatypes.ObjectType.CYCLIST))}
  return {'objects': float(present.sum()),
          'valid_current': float(valid[:, CURRENT_TIME_INDEX].sum()),
          **shares}


def scenario_statistics(scenario) -> dict:
  """Every statistic of one scenario (floats; nan where undefined)."""
  return {**object_counts(scenario), **sdc_kinematics(scenario),
          **map_contents(scenario), **object_spacing(scenario)}
