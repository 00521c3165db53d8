"""Per-step tokenization, jitted and batch-agnostic (see `layouts.py`).

`tokenize(state, static, config)` reads the SDC's current *simulated* pose,
moves the static rectangles and the current objects into its frame, crops
to the field of view, picks tokens and computes S_route. Everything is
array code over leading batch dims `...` (no Python loops over batch,
objects or time), so it runs inside `env.rollout`'s `lax.scan` through
`make_observation_fn`.
"""

from __future__ import annotations

from typing import Any, Callable

import chex
import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from cplanner_jax.data.datatypes import wrap_yaw
from cplanner_jax.sim import geometry
from cplanner_jax.sim.state import SimulatorState
from cplanner_jax.tokenize import layouts
from cplanner_jax.tokenize import route as route_lib
from cplanner_jax.tokenize import config as config_lib
from cplanner_jax.tokenize import static as static_lib
from cplanner_jax.tokenize.config import TokenizerConfig
from cplanner_jax.tokenize.layouts import LatentDriverType, TokenType
from cplanner_jax.tokenize.static import Rectangles, TokenizerStatic


@struct.dataclass
class Observation:
  """The planner's input at one step.

  Attributes:
    tokens: `[..., 188, C]` float32, C = 6 (default) or 7 ('latentdriver',
      type in column 0); masked rows are all zero.
    types: `[..., 188]` int32, `TokenType` or `LatentDriverType`.
    mask: `[..., 188]` bool, True for real tokens.
    route: `[..., P, 3]` float32 S_route (x, y, yaw) in the ego frame;
      default: x, y / route_xy_scale and yaw / yaw_scale when normalised;
      'latentdriver': m and degrees.
    route_mask: `[..., P]` bool.
  """

  tokens: Any
  types: Any
  mask: Any
  route: Any
  route_mask: Any


@struct.dataclass
class _Boxes:
  """Boxes at the current step in one frame: fields `[...]` for the ego,
  `[..., N]` for the objects (xy with a trailing 2)."""

  xy: Any
  yaw: Any
  width: Any
  length: Any
  speed: Any
  valid: Any


@struct.dataclass
class _Objects(_Boxes):
  """Current objects in the ego frame, fields `[..., N]`; `yaw` is the
  unwrapped difference `yaw - ego yaw` of the stored yaws, rad (each in
  [-pi, pi), so the difference lies in (-2 pi, 2 pi)): the 'latentdriver'
  layout feeds it as it is, the default layout wraps it."""

  is_sdc: Any
  object_types: Any


def _current_objects(state: SimulatorState) -> tuple[_Boxes, _Objects]:
  current = jax.tree.map(lambda a: a[..., 0], state.current_sim_trajectory)
  speed = jnp.sqrt(current.vel_x**2 + current.vel_y**2)
  sdc = state.sdc_index[..., None]
  take = lambda a: jnp.take_along_axis(a, sdc, axis=-1)[..., 0]
  ego = _Boxes(xy=jnp.stack([take(current.x), take(current.y)], -1),
             yaw=take(current.yaw), width=take(current.width),
             length=take(current.length), speed=take(speed),
             valid=take(current.valid))
  xy = geometry.to_local_frame(jnp.stack([current.x, current.y], -1),
                               ego.xy[..., None, :], ego.yaw[..., None])
  objects = _Objects(
      xy=xy, yaw=current.yaw - ego.yaw[..., None],
      width=current.width, length=current.length, speed=speed,
      valid=current.valid, is_sdc=state.object_metadata.is_sdc,
      object_types=state.object_metadata.object_types)
  return ego, objects


def _in_fov(xy: jax.Array, config: TokenizerConfig) -> jax.Array:
  """`[..., K, 2] -> [..., K]`: centre inside the FOV, borders included."""
  half_length, half_width = config.half_fov
  return (jnp.abs(xy[..., 0]) <= half_length) & (jnp.abs(xy[..., 1]) <=
                                                   half_width)


def _local_rectangles(rectangles: Rectangles, ego: _Boxes):
  """Rectangles' centres `[..., K, 2]` and yaw deltas `[..., K]` (rad,
  unwrapped) in the ego frame."""
  xy = geometry.to_local_frame(rectangles.xy, ego.xy[..., None, :],
                               ego.yaw[..., None])
  return xy, rectangles.yaw - ego.yaw[..., None]


def _pad_last(values: jax.Array, size: int, axis: int) -> jax.Array:
  """Zero-pads `axis` (negative) up to `size`."""
  missing = size - values.shape[axis]
  if missing <= 0:
    return values
  widths = [(0, 0)] * values.ndim
  widths[axis] = (0, missing)
  return jnp.pad(values, widths)


def _fit(tree, size: int):
  """Pads (zeros) or truncates the per-item axis of a `_Objects` or
  `Rectangles` to `size`; `xy` leaves carry one more trailing axis."""
  item_ndim = tree.valid.ndim

  def fit(leaf):
    axis = -2 if leaf.ndim > item_ndim else -1
    leaf = _pad_last(leaf, size, axis)
    return jax.lax.slice_in_dim(leaf, 0, size, axis=leaf.ndim + axis)

  return jax.tree.map(fit, tree)


def _nearest(features: jax.Array, xy: jax.Array, candidate: jax.Array,
             k: int) -> tuple[jax.Array, jax.Array]:
  """The `k` candidates nearest to the origin, nearest first.

  Args:
    features: `[..., K, C]`.
    xy: `[..., K, 2]` positions ranked by distance to (0, 0).
    candidate: `[..., K]` bool.
    k: how many to keep; K < k is zero-padded.

  Returns:
    `(features [..., k, C] with non-candidates zeroed, mask [..., k])`.
  """
  features = _pad_last(features, k, -2)
  xy = _pad_last(xy, k, -2)
  candidate = _pad_last(candidate, k, -1)
  distance2 = jnp.sum(xy**2, -1)
  # top_k breaks ties by the lower index, so selection is deterministic.
  _, index = jax.lax.top_k(jnp.where(candidate, -distance2, -jnp.inf), k)
  mask = jnp.take_along_axis(candidate, index, -1)
  picked = jnp.take_along_axis(features, index[..., None], -2)
  return jnp.where(mask[..., None], picked, 0.0), mask


def _rectangle_features(xy, yaw, rectangles: Rectangles) -> jax.Array:
  """`[..., K, 6]`: x, y, w, h, yaw (rad), id."""
  return jnp.concatenate([
      xy, rectangles.width[..., None], rectangles.length[..., None],
      yaw[..., None], rectangles.ids[..., None]], -1)


def _normalise(features: jax.Array, last_scale: float,
               config: TokenizerConfig) -> jax.Array:
  if not config.normalize:
    return features
  scale = np.array([config.x_scale, config.y_scale, config.size_scale,
                    config.size_scale, config.yaw_scale, last_scale],
                   np.float32)
  return features / scale


def _default_tokens(ego: _Boxes, objects: _Objects, static: TokenizerStatic,
                    config: TokenizerConfig):
  groups = []  # (features [..., k, 6], mask [..., k], types [..., k])
  for rectangles, count, kind in (
      (static.road, config.num_road_tokens, TokenType.ROAD),
      (static.route, config.num_route_tokens, TokenType.ROUTE)):
    xy, yaw = _local_rectangles(rectangles, ego)
    yaw = wrap_yaw(yaw)
    features = _normalise(_rectangle_features(xy, yaw, rectangles),
                          config.id_scale, config)
    candidate = rectangles.valid & _in_fov(xy, config)
    features, mask = _nearest(features, xy, candidate, count)
    groups.append((features, mask, jnp.where(mask, kind, TokenType.PADDING)))

  token_type = jnp.asarray(layouts.OBJECT_TO_TOKEN_TYPE)[
      jnp.clip(objects.object_types, 0,
               len(layouts.OBJECT_TO_TOKEN_TYPE) - 1)]
  features = jnp.concatenate([
      objects.xy, objects.width[..., None], objects.length[..., None],
      wrap_yaw(objects.yaw)[..., None], objects.speed[..., None],
      token_type[..., None].astype(jnp.float32)], -1)
  candidate = objects.valid & ~objects.is_sdc & _in_fov(objects.xy, config)
  picked, mask = _nearest(features, objects.xy, candidate,
                          config.num_neighbours)
  kinds = jnp.where(mask, picked[..., -1].astype(jnp.int32),
                    TokenType.PADDING)
  groups.append((_normalise(picked[..., :6], config.speed_scale, config),
                 mask, kinds))

  zeros = jnp.zeros_like(ego.yaw)
  ego_features = jnp.stack([zeros, zeros, ego.width, ego.length, zeros,
                            ego.speed], -1)[..., None, :]
  ego_mask = ego.valid[..., None]
  ego_features = jnp.where(
      ego_mask[..., None],
      _normalise(ego_features, config.speed_scale, config), 0.0)
  groups.append((ego_features, ego_mask,
                 jnp.where(ego_mask, TokenType.EGO, TokenType.PADDING)))
  features, masks, kinds = zip(*groups)
  tokens = jnp.concatenate(features, -2)
  mask = jnp.concatenate(masks, -1)
  types = jnp.concatenate(kinds, -1)
  return tokens, types.astype(jnp.int32), mask


def _latentdriver_road_rows(candidate: jax.Array, k: int) -> jax.Array:
  """Row indices `[..., k]` the harness keeps, in storage order.

  With n >= k candidates it keeps the *last* k; with n < k all of them
  plus the first k - n non-candidate rows.
  """
  size = candidate.shape[-1]
  index = jnp.arange(size)
  # One top_k ranks candidates above non-candidates, later candidates first
  # and earlier non-candidates first (a cumsum would be O(size^2) on CPU).
  key = jnp.where(candidate, size + index, size - 1 - index)
  _, rows = jax.lax.top_k(key, k)
  return jnp.sort(rows, axis=-1)


def _latentdriver_tokens(ego: _Boxes, objects: _Objects,
                         static: TokenizerStatic, config: TokenizerConfig):
  degrees = np.float32(180 / np.pi)

  def typed(features, mask, kind):
    kinds = jnp.where(mask, kind, LatentDriverType.PADDING)
    rows = jnp.concatenate([kinds[..., None].astype(jnp.float32), features],
                           -1)
    return jnp.where(mask[..., None], rows, 0.0), kinds

  # Route: the first stored rectangles, not cropped.
  route = _fit(static.route, config.num_route_tokens)
  xy, yaw = _local_rectangles(route, ego)
  route_rows, route_types = typed(
      _rectangle_features(xy, yaw * degrees, route), route.valid,
      LatentDriverType.ROUTE)

  # Objects: dataset order, padded/truncated to num_neighbours + 1 slots.
  # Yaw is `yaw - ego yaw` unwrapped, as the harness feeds it (e.g. ego
  # 170 deg, object -175 deg -> -345 deg, not 15 deg).
  objects = _fit(objects, config.num_neighbours + 1)
  is_sdc = objects.is_sdc
  sdc_zero = lambda a: jnp.where(is_sdc, 0.0, a)
  features = jnp.concatenate([
      jnp.where(is_sdc[..., None], 0.0, objects.xy),
      objects.width[..., None], objects.length[..., None],
      sdc_zero(objects.yaw * degrees)[..., None], objects.speed[..., None]],
                             -1)
  visible = objects.valid & _in_fov(objects.xy, config)
  object_rows, object_types = typed(features, visible | is_sdc,
                                    LatentDriverType.OBJECT)
  object_types = jnp.where(is_sdc, LatentDriverType.EGO, object_types)
  object_rows = object_rows.at[..., 0].set(object_types.astype(jnp.float32))

  # Road: ego frame, FOV crop, then the harness's storage-order pick.
  road = _fit(static.road, max(static.road.num_rectangles,
                                config.num_road_tokens))
  xy, yaw = _local_rectangles(road, ego)
  road_features = _rectangle_features(xy, yaw * degrees, road)
  candidate = road.valid & _in_fov(xy, config)
  road_rows = _latentdriver_road_rows(candidate, config.num_road_tokens)
  road_mask = jnp.take_along_axis(candidate, road_rows, -1)
  road_features = jnp.take_along_axis(road_features, road_rows[..., None], -2)
  road_rows_out, road_types = typed(road_features, road_mask,
                                    LatentDriverType.ROAD)

  tokens = jnp.concatenate([route_rows, object_rows, road_rows_out], -2)
  types = jnp.concatenate([route_types, object_types, road_types],
                          -1).astype(jnp.int32)
  return tokens, types, types != LatentDriverType.PADDING


def tokenize(state: SimulatorState, static: TokenizerStatic,
             config: TokenizerConfig = TokenizerConfig()) -> Observation:
  """The observation of the SDC at `state.timestep`.

  Args:
    state: `[...]` simulator state.
    static: `[...]` from `build_static` (same leading dims as `state`, or
      none for one scenario shared by the batch).
    config: `TokenizerConfig` (hashable; pass it as a static argument or
      close over it under `jax.jit`; an entry point converts a ConfigDict
      once, `TokenizerConfig.from_config`).

  Returns:
    `Observation` with leading dims `...`.
  """
  config_lib.require(config, 'tokenize')
  static_lib.check_static(static, config)
  batch = state.batch_shape
  static_batch = np.shape(static.num_road_segments)
  if static_batch != batch:
    if static_batch:
      raise ValueError(f'tokenize: static batch shape {static_batch} does '
                       f'not match the state batch shape {batch}')
    static = jax.tree.map(lambda a: jnp.broadcast_to(a, batch + a.shape),
                          static)
  ego, objects = _current_objects(state)
  if config.layout == 'latentdriver':
    tokens, types, mask = _latentdriver_tokens(ego, objects, static, config)
  else:
    tokens, types, mask = _default_tokens(ego, objects, static, config)
  route, route_mask = route_lib.route_features(
      static.log_path, ego.xy, ego.yaw, num_points=config.num_route_points,
      spacing=config.route_point_spacing)
  if config.layout == 'latentdriver':
    route = route.at[..., 2].multiply(np.float32(180 / np.pi))
  elif config.normalize:
    route = route / np.array([config.route_xy_scale, config.route_xy_scale,
                              config.yaw_scale], np.float32)
  chex.assert_shape(tokens, (*batch, config.num_tokens, config.num_features))
  chex.assert_shape([types, mask], (*batch, config.num_tokens))
  return Observation(tokens=tokens.astype(jnp.float32), types=types,
                     mask=mask, route=route, route_mask=route_mask)


def raw_tokens(observation: Observation,
               config: TokenizerConfig = TokenizerConfig()
               ) -> tuple[jax.Array, jax.Array]:
  """Undoes the default layout's normalisation (for plots and debugging).

  Returns:
    `(tokens [..., 188, 6], route [..., P, 3])` in m, rad and m/s; the
    'latentdriver' layout's 6 feature columns (type dropped) as they are.
  """
  config_lib.require(config, 'raw_tokens')
  if config.layout == 'latentdriver':
    return observation.tokens[..., 1:], observation.route
  if not config.normalize:
    return observation.tokens, observation.route
  road_and_route = (np.arange(config.num_tokens) <
                    config.num_road_tokens + config.num_route_tokens)
  scale = np.zeros((config.num_tokens, 6), np.float32)
  scale[:] = [config.x_scale, config.y_scale, config.size_scale,
              config.size_scale, config.yaw_scale, 0.0]
  scale[:, 5] = np.where(road_and_route, config.id_scale, config.speed_scale)
  tokens = observation.tokens * scale
  route = observation.route * np.array(
      [config.route_xy_scale, config.route_xy_scale, config.yaw_scale],
      np.float32)
  return tokens, route


def ego_speed(observation: Observation,
              config: TokenizerConfig = TokenizerConfig()) -> jax.Array:
  """`[...]` the ego's speed (m/s) as its token carries it (0 where the
  ego is masked): what a policy may know of its own speed."""
  tokens, _ = raw_tokens(observation, config)
  ego_type = (LatentDriverType.EGO if config.layout == 'latentdriver' else
              TokenType.EGO)
  is_ego = observation.types == ego_type
  return jnp.sum(jnp.where(is_ego, tokens[..., layouts.SPEED_COLUMN], 0.0),
                 axis=-1)


def make_observation_fn(static: TokenizerStatic,
                        config: TokenizerConfig = TokenizerConfig()
                        ) -> Callable[[SimulatorState], Observation]:
  """`observation_fn(state)` for `env.rollout`, with `static` closed over.

  For a batch, build one inside the vmapped per-scenario function (so
  `static` is that scenario's slice), or pass a `[B, ...]` `static` with a
  `[B]` state: `tokenize` is batch-agnostic.
  """
  config_lib.require(config, 'make_observation_fn')

  def observation_fn(state: SimulatorState) -> Observation:
    return tokenize(state, static, config)

  return observation_fn
