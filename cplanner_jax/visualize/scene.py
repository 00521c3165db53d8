"""Matplotlib rendering of scenarios: roadgraph by type, objects as boxes.

Reusable pieces (`plot_roadgraph`, `plot_objects`, `plot_trajectories`)
draw on a given axes, optionally in a local frame `frame = (x, y, yaw)`
(e.g. the SDC at the current step), so other plots (tokens, rollouts) can
stack on top of them. Inputs are unbatched NumPy/JAX pytrees.
"""

from __future__ import annotations

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import patches  # noqa: E402

from cplanner_jax.data import datatypes  # noqa: E402
from cplanner_jax.data.datatypes import MapType, ObjectType  # noqa: E402

# (colour, linewidth, linestyle) per roadgraph type group.
_STYLE = {
    'lane': ('#b0b0b0', 0.6, (0, (4, 3))),
    'bike_lane': ('#8fd18f', 0.8, (0, (1, 2))),
    'white': ('#f0f0f0', 0.9, '-'),
    'broken_white': ('#f0f0f0', 0.8, (0, (3, 4))),
    'yellow': ('#e8b400', 1.0, '-'),
    'edge': ('#202020', 1.4, '-'),
    'median': ('#7a3d00', 1.4, '-'),
    'crosswalk': ('#6c8ebf', 0.9, '-'),
    'other': ('#999999', 0.6, '-'),
}
_OBJECT_COLOURS = {ObjectType.VEHICLE: '#4c72b0', ObjectType.PEDESTRIAN:
                   '#55a868', ObjectType.CYCLIST: '#8172b2'}
_SDC_COLOUR = '#d62728'


def _group(kind: int) -> str:
  if kind == MapType.LANE_BIKE_LANE:
    return 'bike_lane'
  if kind in (MapType.LANE_UNDEFINED, MapType.LANE_FREEWAY,
              MapType.LANE_SURFACE_STREET):
    return 'lane'
  if kind in (MapType.ROAD_LINE_BROKEN_SINGLE_WHITE,):
    return 'broken_white'
  if kind in (7, 8):
    return 'white'
  if kind in (9, 10, 11, 12, 13):
    return 'yellow'
  if kind in (MapType.ROAD_EDGE_BOUNDARY, MapType.ROAD_EDGE_UNKNOWN):
    return 'edge'
  if kind == MapType.ROAD_EDGE_MEDIAN:
    return 'median'
  if kind == MapType.CROSSWALK:
    return 'crosswalk'
  return 'other'


def _to_frame(x, y, frame):
  if frame is None:
    return x, y
  fx, fy, fyaw = frame
  c, s = np.cos(-fyaw), np.sin(-fyaw)
  dx, dy = x - fx, y - fy
  return c * dx - s * dy, s * dx + c * dy


def plot_roadgraph(ax, roadgraph: datatypes.RoadgraphPoints, frame=None,
                   show_direction: bool = False):
  """Draws each polyline of the roadgraph in the style of its type."""
  valid = np.asarray(roadgraph.valid)
  x = np.asarray(roadgraph.x)[valid]
  y = np.asarray(roadgraph.y)[valid]
  x, y = _to_frame(x, y, frame)
  types = np.asarray(roadgraph.types)[valid]
  ids = np.asarray(roadgraph.ids)[valid]
  # Polylines are runs of equal id.
  cuts = np.nonzero((np.diff(ids) != 0) | (np.diff(types) != 0))[0] + 1
  for run in np.split(np.arange(len(x)), cuts):
    if not len(run):
      continue
    kind = int(types[run[0]])
    if kind == MapType.STOP_SIGN:
      ax.plot(x[run], y[run], marker='o', color='#c00000', ms=4, ls='none')
      continue
    colour, width, style = _STYLE[_group(kind)]
    ax.plot(x[run], y[run], color=colour, lw=width, ls=style, zorder=1)
    if show_direction and _group(kind) in ('edge', 'median') and len(run) > 4:
      k = run[len(run) // 2]
      ax.annotate('', xy=(x[k + 1], y[k + 1]), xytext=(x[k], y[k]),
                  arrowprops=dict(arrowstyle='->', color=colour, lw=1.0))
  ax.set_facecolor('#5a5a5a')


def plot_objects(ax, trajectory: datatypes.Trajectory, metadata, timestep: int,
                 frame=None, highlight=()):
  """Objects valid at `timestep` as oriented boxes; the SDC in red."""
  valid = np.asarray(trajectory.valid)[:, timestep]
  is_sdc = np.asarray(metadata.is_sdc)
  types = np.asarray(metadata.object_types)
  for i in np.nonzero(valid)[0]:
    x, y = float(trajectory.x[i, timestep]), float(trajectory.y[i, timestep])
    yaw = float(trajectory.yaw[i, timestep])
    length = float(trajectory.length[i, timestep])
    width = float(trajectory.width[i, timestep])
    if frame is not None:
      x, y = _to_frame(np.array(x), np.array(y), frame)
      yaw = yaw - frame[2]
    colour = _SDC_COLOUR if is_sdc[i] else _OBJECT_COLOURS.get(int(types[i]),
                                                               '#999999')
    corners = np.array([[length / 2, -width / 2], [length / 2, width / 2],
                        [-length / 2, width / 2], [-length / 2, -width / 2]])
    c, s = np.cos(yaw), np.sin(yaw)
    pts = corners @ np.array([[c, s], [-s, c]]) + [x, y]
    edge = '#ffdd00' if i in highlight else 'black'
    ax.add_patch(patches.Polygon(pts, closed=True, fc=colour, ec=edge,
                                 lw=0.8 if i in highlight else 0.3, zorder=3))


def plot_trajectories(ax, trajectory: datatypes.Trajectory, metadata,
                      start: int = 0, frame=None, only=None):
  """Logged paths from `start` on (valid frames only); SDC thicker."""
  valid = np.asarray(trajectory.valid)
  is_sdc = np.asarray(metadata.is_sdc)
  rows = range(valid.shape[0]) if only is None else only
  for i in rows:
    v = valid[i, start:]
    if v.sum() < 2:
      continue
    x = np.asarray(trajectory.x)[i, start:][v]
    y = np.asarray(trajectory.y)[i, start:][v]
    x, y = _to_frame(x, y, frame)
    if is_sdc[i]:
      ax.plot(x, y, color=_SDC_COLOUR, lw=1.8, zorder=4)
    else:
      ax.plot(x, y, color='#9ecae1', lw=0.6, alpha=0.8, zorder=2)


def check_timestep(timestep: int, num_frames: int,
                   field: str = 'timestep') -> None:
  """Raises ValueError, naming `field`, unless `timestep` is one of
  `num_frames` frames (NumPy would read a negative one from the end and
  JAX clamps one past the end: both draw the wrong frame silently)."""
  if not 0 <= int(timestep) < num_frames:
    raise ValueError(f'{field}={timestep} is not a frame: the frames are '
                     f'0..{num_frames - 1}')


def plot_scenario(scenario: datatypes.Scenario, ax=None, *,
                  timestep: int = datatypes.CURRENT_TIME_INDEX,
                  radius: float = 60.0, sdc_frame: bool = True, title=None,
                  show_direction: bool = False):
  """Roadgraph, objects at `timestep` and future paths around the SDC."""
  check_timestep(timestep, np.shape(scenario.log_trajectory.valid)[-1])
  if ax is None:
    _, ax = plt.subplots(figsize=(6, 6))
  traj = scenario.log_trajectory
  sdc = int(np.argmax(np.asarray(scenario.object_metadata.is_sdc)))
  frame = (float(traj.x[sdc, timestep]), float(traj.y[sdc, timestep]),
           float(traj.yaw[sdc, timestep])) if sdc_frame else None
  plot_roadgraph(ax, scenario.roadgraph_points, frame,
                 show_direction=show_direction)
  plot_trajectories(ax, traj, scenario.object_metadata, timestep, frame)
  interest = np.nonzero(np.asarray(
      scenario.object_metadata.objects_of_interest))[0]
  plot_objects(ax, traj, scenario.object_metadata, timestep, frame,
               highlight=set(interest.tolist()))
  if frame is not None:
    ax.set_xlim(-radius * 0.6, radius * 1.4)
    ax.set_ylim(-radius, radius)
  ax.set_aspect('equal')
  ax.set_xticks([])
  ax.set_yticks([])
  if title:
    ax.set_title(title, fontsize=9)
  return ax


def save_scenario_png(scenario, path, *, title=None, size=4.0, dpi=90,
                      **kwargs):
  """Renders one scenario to a small PNG file."""
  fig, ax = plt.subplots(figsize=(size, size))
  try:
    plot_scenario(scenario, ax, title=title, **kwargs)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
  finally:
    plt.close(fig)
