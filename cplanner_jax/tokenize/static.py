"""Per-scenario static preprocessing (NumPy, once at load time).

`build_static(scenario, config)` turns the road edges and the SDC's logged
trajectory into fixed-size padded rectangle sets in the *global* frame, so
that the per-step tokenizer (`tokens.py`) only transforms, crops and picks.

Rectangles (the PlanT / EasyChauffeur construction):
  1. polylines are simplified with RDP (`rdp.py`, epsilon `rdp_epsilon`;
     segment distance in the default layout, the classic infinite-line
     distance in the 'latentdriver' layout);
  2. each simplified segment becomes a rectangle centred on its midpoint,
     length h = segment length, yaw = segment heading (atan2), width
     `road_width` (road) or the SDC's width (route);
  3. a segment longer than `max_segment_length` is split into
     `ceil(h / max_segment_length)` equal pieces of the same yaw and width.

Default layout:
  * road polylines: maximal runs of consecutive roadgraph points that are
    valid road edges (types 15, 16) with the same id and type; a validity
    gap or an id change starts a new polyline; runs need >= 2 points;
    zero-length segments are dropped;
  * segment id: index of the rectangle along its own polyline after
    splitting (0, 1, 2, ...);
  * route: the SDC's logged xy at *valid* frames only; width = this
    scenario's SDC width;
  * beyond `max_road_segments`, the rectangles nearest to the SDC's logged
    path are kept (in storage order); beyond `max_route_segments`, the first.

'latentdriver' layout (that harness's preprocessing, see `layouts.py`):
  * one polyline per roadgraph id in ascending id order, *skipping the last
    id*, kept if it has > 2 points and its first point is a road edge;
    points of all validities; no run splitting;
  * points rounded to 1 cm before RDP, in float32 (`_round_cm_float32`),
    road and route alike; RDP with the infinite-line distance;
  * id = index of the simplified segment within its polyline; split pieces
    get `id + k` (so ids repeat after a split), zero-length segments kept;
  * route: all logged frames of the SDC, invalid ones included (they hold
    -1, so the route can jump to (-1, -1));
  * truncation by storage order (first `max_road_segments`).
"""

from __future__ import annotations

from typing import Any

import chex
import jax
import numpy as np
from flax import struct

from cplanner_jax.data import datatypes
from cplanner_jax.tokenize import rdp as rdp_lib
from cplanner_jax.tokenize import config as config_lib
from cplanner_jax.tokenize.config import TokenizerConfig


@struct.dataclass
class Rectangles:
  """Oriented rectangles in the global frame, fields `[..., K]`.

  Attributes:
    xy: `[..., K, 2]` float32 centre.
    yaw: `[..., K]` float32 heading, rad.
    width: `[..., K]` float32 extent across the heading, m.
    length: `[..., K]` float32 extent along the heading, m.
    ids: `[..., K]` float32 segment index (see module docstring).
    valid: `[..., K]` bool; padding rows are all zero.
  """

  xy: Any
  yaw: Any
  width: Any
  length: Any
  ids: Any
  valid: Any

  @property
  def num_rectangles(self) -> int:
    return self.valid.shape[-1]


@struct.dataclass
class LogPath:
  """The SDC's logged trajectory at its valid frames, compacted to the front.

  Attributes:
    xy: `[..., T, 2]` float32.
    yaw: `[..., T]` float32, rad.
    arc_length: `[..., T]` float32 cumulative distance from the first valid
      frame, m.
    valid: `[..., T]` bool; True for the first `num_valid` entries.
  """

  xy: Any
  yaw: Any
  arc_length: Any
  valid: Any


@struct.dataclass
class TokenizerStatic:
  """Everything per scenario the per-step tokenizer needs (batchable).

  Attributes:
    road: `[..., max_road_segments]` road-edge rectangles.
    route: `[..., max_route_segments]` route rectangles.
    log_path: `[..., T]` for the route feature S_route.
    num_road_segments: `[...]` int32 road rectangles before truncation.
    num_route_segments: `[...]` int32 route rectangles before truncation.
    layout: the `TokenizerConfig.layout` it was built for (static metadata,
      not a leaf; `tokenize` refuses a mismatch).
  """

  road: Rectangles
  route: Rectangles
  log_path: LogPath
  num_road_segments: Any
  num_route_segments: Any
  layout: str = struct.field(pytree_node=False, default='default')


def _segments_to_rectangles(points: np.ndarray, width: float,
                            max_length: float, latentdriver: bool):
  """One simplified polyline `[Q, 2]` -> rectangle columns.

  Returns:
    `(xy [K, 2], yaw [K], width [K], length [K], ids [K])` float64.
  """
  starts, ends = points[:-1], points[1:]
  vectors = ends - starts
  lengths = np.hypot(vectors[:, 0], vectors[:, 1])
  headings = np.arctan2(vectors[:, 1], vectors[:, 0])
  segment_ids = np.arange(len(lengths), dtype=np.float64)
  if not latentdriver:
    keep = lengths > 0
    starts, vectors, lengths, headings = (starts[keep], vectors[keep],
                                          lengths[keep], headings[keep])
  pieces = np.where(lengths > max_length,
                    np.ceil(lengths / max_length), 1).astype(np.int64)
  segment = np.repeat(np.arange(len(lengths)), pieces)
  # Piece k of n covers [k / n, (k + 1) / n] of its segment.
  first_piece = np.cumsum(pieces) - pieces
  piece = np.arange(len(segment)) - np.repeat(first_piece, pieces)
  fraction = (piece + 0.5) / pieces[segment]
  xy = starts[segment] + fraction[:, None] * vectors[segment]
  length = lengths[segment] / pieces[segment]
  if latentdriver:
    ids = segment_ids[segment] + piece
  else:
    ids = np.arange(len(segment), dtype=np.float64)
  return (xy, headings[segment], np.full(len(segment), width), length, ids)


def _round_cm_float32(xy: np.ndarray) -> np.ndarray:
  """The harness's 1 cm rounding: `[P, 2]` -> `[P, 2]` float64.

  Where: on the raw polyline points, before RDP, for every road polyline
  and for the route (docs/LATENTDRIVER.md: "Points rounded to 1 cm, RDP ...";
  the route uses "the same RDP + split"). How: the harness holds Waymax's
  float32 coordinates and calls `np.round(points, 2)` on them, which
  scales by 100, rounds half to even and scales back *in float32*; near a
  half-centimetre the float32 product can land on (or off) the tie where
  the float64 one does not (float32(1.015) -> 1.02, float64 -> 1.01), so
  we round in float32 too. The result is widened exactly to float64 for
  the rest of the construction, like the harness's float64 RDP.
  """
  return np.round(np.asarray(xy, np.float32), 2).astype(np.float64)


def _road_polylines(roadgraph: datatypes.RoadgraphPoints,
                    latentdriver: bool) -> list[np.ndarray]:
  """Road-edge polylines `[P_i, 2]` float64, in storage order ('latentdriver':
  rounded to 1 cm in float32)."""
  xy = np.stack([np.asarray(roadgraph.x, np.float64),
                 np.asarray(roadgraph.y, np.float64)], -1)
  ids = np.asarray(roadgraph.ids)
  types = np.asarray(roadgraph.types)
  is_edge = np.isin(types, datatypes.MapType.ROAD_EDGES)
  if latentdriver:
    polylines = []
    for polyline_id in np.unique(ids)[:-1]:  # the harness skips the last id
      members = np.flatnonzero(ids == polyline_id)
      if len(members) > 2 and is_edge[members[0]]:
        polylines.append(_round_cm_float32(xy[members]))
    return polylines
  member = is_edge & np.asarray(roadgraph.valid, bool)
  # A run starts at a member whose predecessor is not a member of the same
  # polyline (different id or type, or not a member at all).
  same_as_previous = np.zeros_like(member)
  same_as_previous[1:] = (member[:-1] & (ids[1:] == ids[:-1]) &
                          (types[1:] == types[:-1]))
  starts = np.flatnonzero(member & ~same_as_previous)
  run_id = np.cumsum(member & ~same_as_previous) - 1
  polylines = []
  for run in range(len(starts)):
    points = xy[member & (run_id == run)]
    if len(points) >= 2:
      polylines.append(points)
  return polylines


def _rectangles_from_polylines(polylines, width, config, latentdriver):
  """Polylines `[P_i, 2]` -> concatenated rectangle columns (see
  `_segments_to_rectangles`), RDP's distance chosen by the layout."""
  # The harness simplifies with the classic infinite-line distance; the
  # default layout keeps GEOS's segment distance (shapely-identical).
  distance = 'line' if latentdriver else 'segment'
  columns = [_segments_to_rectangles(
      rdp_lib.rdp(points, config.rdp_epsilon, distance), width,
      config.max_segment_length, latentdriver) for points in polylines]
  if not columns:
    return tuple(np.zeros((0, 2)) if i == 0 else np.zeros(0)
                 for i in range(5))
  return tuple(np.concatenate(c) for c in zip(*columns))


def _pad_rectangles(columns, size: int, keep=None) -> Rectangles:
  """Pads/truncates rectangle columns to `size`; `keep` are row indices."""
  xy, yaw, width, length, ids = columns
  if keep is None:
    keep = np.arange(min(len(yaw), size))
  count = len(keep)

  def pad(values, shape=()):
    out = np.zeros((size, *shape), np.float32)
    out[:count] = values[keep]
    return out

  valid = np.zeros(size, bool)
  valid[:count] = True
  return Rectangles(xy=pad(xy, (2,)), yaw=pad(yaw), width=pad(width),
                    length=pad(length), ids=pad(ids), valid=valid)


def _sdc_log(scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
  """`(xy [T, 2] f64, yaw [T], valid [T], width)` of the SDC's log."""
  is_sdc = np.asarray(scenario.object_metadata.is_sdc, bool)
  if is_sdc.ndim != 1:
    raise ValueError('build_static: expects one unbatched scenario '
                     f'(object_metadata.is_sdc of shape {is_sdc.shape}); '
                     'use build_static_batch for a batch')
  if is_sdc.sum() != 1:
    raise ValueError('build_static: object_metadata.is_sdc must mark exactly '
                     f'one object, marks {int(is_sdc.sum())}')
  sdc = int(np.argmax(is_sdc))
  log = scenario.log_trajectory
  valid = np.asarray(log.valid, bool)[sdc]
  if not valid.any():
    raise ValueError('build_static: log_trajectory.valid is False at every '
                     f'frame for the SDC (object {sdc})')
  xy = np.stack([np.asarray(log.x, np.float64)[sdc],
                 np.asarray(log.y, np.float64)[sdc]], -1)
  yaw = np.asarray(log.yaw, np.float64)[sdc]
  width = float(np.asarray(log.width, np.float64)[sdc][valid].mean())
  return xy, yaw, valid, width


def _log_path(xy, yaw, valid) -> LogPath:
  num_frames = len(valid)
  count = int(valid.sum())
  path_xy = np.zeros((num_frames, 2), np.float32)
  path_yaw = np.zeros(num_frames, np.float32)
  arc_length = np.zeros(num_frames, np.float32)
  path_xy[:count] = xy[valid]
  path_yaw[:count] = yaw[valid]
  steps = np.hypot(*np.diff(xy[valid], axis=0).T)
  arc_length[1:count] = np.cumsum(steps)
  path_valid = np.arange(num_frames) < count
  return LogPath(xy=path_xy, yaw=path_yaw, arc_length=arc_length,
                 valid=path_valid)


def _nearest_to_path(road_xy: np.ndarray, path_xy: np.ndarray,
                     size: int) -> np.ndarray:
  """Indices of the `size` rectangles nearest to the path, storage order."""
  distance2 = np.full(len(road_xy), np.inf)
  for chunk in range(0, len(road_xy), 4096):  # bounds the [K, T] memory
    delta = road_xy[chunk:chunk + 4096, None, :] - path_xy[None]
    distance2[chunk:chunk + 4096] = (delta**2).sum(-1).min(-1)
  return np.sort(np.argsort(distance2, kind='stable')[:size])


def build_static(scenario: Any, config: TokenizerConfig = TokenizerConfig()
                 ) -> TokenizerStatic:
  """Static tokenizer inputs of one unbatched scenario.

  Args:
    scenario: a `datatypes.Scenario` or `SimulatorState` (anything with
      `log_trajectory [N, T]`, `object_metadata [N]` and
      `roadgraph_points [R]`), NumPy or JAX leaves.
    config: a `TokenizerConfig` (an entry point converts a ConfigDict once,
      `TokenizerConfig.from_config`).

  Returns:
    A `TokenizerStatic` of NumPy arrays.
  """
  config_lib.require(config, 'build_static')
  latentdriver = config.layout == 'latentdriver'
  scenario = jax.tree.map(np.asarray, scenario)
  xy, yaw, valid, width = _sdc_log(scenario)

  road = _rectangles_from_polylines(
      _road_polylines(scenario.roadgraph_points, latentdriver),
      config.road_width, config, latentdriver)
  num_road = len(road[1])
  keep = None
  if not latentdriver and num_road > config.max_road_segments:
    keep = _nearest_to_path(road[0], xy[valid], config.max_road_segments)
  road_rectangles = _pad_rectangles(road, config.max_road_segments, keep)

  if latentdriver:
    route_points = _round_cm_float32(xy)
  else:
    route_points = xy[valid]
  route = _rectangles_from_polylines(
      [route_points] if len(route_points) >= 2 else [], width, config,
      latentdriver)
  route_rectangles = _pad_rectangles(route, config.max_route_segments)

  return TokenizerStatic(
      road=road_rectangles, route=route_rectangles,
      log_path=_log_path(xy, yaw, valid),
      num_road_segments=np.int32(num_road),
      num_route_segments=np.int32(len(route[1])), layout=config.layout)


def build_static_batch(scenarios,
                       config: TokenizerConfig = TokenizerConfig()
                       ) -> TokenizerStatic:
  """`build_static` of each scenario, stacked to `[B, ...]`.

  Args:
    scenarios: a sequence of unbatched scenarios, or one batched scenario /
      state with a single leading batch axis.
  """
  if hasattr(scenarios, 'object_metadata'):
    batch = np.asarray(scenarios.object_metadata.is_sdc).shape[0]
    scenarios = [jax.tree.map(lambda a, i=i: np.asarray(a)[i], scenarios)
                 for i in range(batch)]
  statics = [build_static(s, config) for s in scenarios]
  return jax.tree.map(lambda *leaves: np.stack(leaves), *statics)


def check_static(static: TokenizerStatic, config: TokenizerConfig) -> None:
  """Asserts `static` was built for `config`'s layout and sizes (any batch).
  """
  if static.layout != config.layout:
    raise ValueError(f'TokenizerStatic.layout={static.layout!r} was built '
                     f'for another layout than tokenizer.layout='
                     f'{config.layout!r}; rebuild it with build_static')
  batch = np.shape(static.num_road_segments)
  chex.assert_shape(static.road.valid, (*batch, config.max_road_segments))
  chex.assert_shape(static.route.valid, (*batch, config.max_route_segments))
  chex.assert_shape(static.log_path.xy, (*batch, None, 2))
