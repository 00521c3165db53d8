"""Tokenizer settings as a frozen (hashable, jit-static) dataclass.

`TokenizerConfig` owns every number of the scene tokenizer: its field
defaults are the project's layout, and `TokenizerConfig.for_layout(
'latentdriver')` the LatentDriver harness' variant. The `ml_collections`
config of the command lines (`cplanner_jax/configs/tokenizer.py`, re-exported
by the repository's `configs/tokenizer.py`) is built from this class, and
`TokenizerConfig.from_config` turns an edited ConfigDict of the same fields
back into it.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from cplanner_jax import config_files

LAYOUTS = ('default', 'latentdriver')
# The fields in which a layout differs from the defaults: that harness
# feeds raw m / deg / m/s (docs/LATENTDRIVER.md; `layouts.py` lists every
# other difference, all in how tokens are laid out, none in these numbers).
LAYOUT_FIELDS = {'default': {}, 'latentdriver': {'normalize': False}}


@dataclasses.dataclass(frozen=True)
class TokenizerConfig:
  """Every number of the scene tokenizer.

  Attributes:
    layout: 'default' (this project: nearest-first selection, masks,
      normalised features) or 'latentdriver' (that harness's exact layout,
      see `layouts.py`).
    fov_length: longitudinal field of view, m; x in [-L/2, L/2].
    fov_width: lateral field of view, m; y in [-W/2, W/2]. Both borders
      belong to the field of view.
    num_road_tokens: road rectangles per observation.
    num_route_tokens: route rectangles per observation.
    num_neighbours: neighbour objects per observation (the ego is extra).
    rdp_epsilon: Ramer-Douglas-Peucker tolerance, m.
    max_segment_length: simplified segments longer than this are split into
      `ceil(h / max_segment_length)` equal pieces, m.
    road_width: width of a road rectangle, m.
    max_road_segments: road rectangles stored per scenario (static padding).
    max_route_segments: route rectangles stored per scenario. The
      'latentdriver' layout keeps the first `num_route_tokens` of them.
    num_route_points: points of the route feature S_route.
    route_point_spacing: arc-length spacing of the S_route points, m.
    normalize: divide the default layout's features by the scales below.
      The 'latentdriver' layout is raw (m, deg, m/s) and requires False.
    x_scale, y_scale: position scales (the FOV half extents), m.
    size_scale: width/length scale (the max segment length), m.
    yaw_scale: yaw scale, rad (yaw in [-pi, pi) -> [-1, 1)).
    speed_scale: speed scale, m/s (the IDM desired speed).
    id_scale: road/route segment-index scale.
    route_xy_scale: S_route position scale, m (the span of S_route:
      `num_route_points * route_point_spacing`).
  """

  layout: str = 'default'
  # Field of view in the ego frame (docs/PAPER.md): x in [-40, 40], y in
  # [-10, 10] m, borders inside.
  fov_length: float = 80.0
  fov_width: float = 20.0
  # Tokens: N_rd road, N_rt route, N_neighbor neighbours (+ 1 ego) = 188.
  num_road_tokens: int = 40
  num_route_tokens: int = 20
  num_neighbours: int = 127
  # Rectangles: RDP tolerance (m), split length (m), road width (m).
  rdp_epsilon: float = 0.5
  max_segment_length: float = 10.0
  road_width: float = 0.5
  # Static padding per scenario: LatentDriver stores 1000 road segments; the
  # route of a 9.1 s log needs < 128 (<= 90 segments + 1 per 10 m).
  max_road_segments: int = 1000
  max_route_segments: int = 128
  # S_route: 20 points every 2 m of logged arc length from the ego's
  # projection (40 m, the FOV's front half).
  num_route_points: int = 20
  route_point_spacing: float = 2.0
  # Normalisation of the default layout (feature / scale): x / 40, y / 10
  # (FOV half extents), w, h / 10 (max segment length), yaw / pi (rad),
  # speed / 30 (IDM desired speed, m/s), id / 100, S_route x, y / 40 (its
  # span).
  normalize: bool = True
  x_scale: float = 40.0
  y_scale: float = 10.0
  size_scale: float = 10.0
  yaw_scale: float = math.pi
  speed_scale: float = 30.0
  id_scale: float = 100.0
  route_xy_scale: float = 40.0

  def __post_init__(self):
    if self.layout not in LAYOUTS:
      raise ValueError(f'tokenizer.layout must be one of {LAYOUTS}, '
                       f'got {self.layout!r}')
    if self.layout == 'latentdriver' and self.normalize:
      raise ValueError('tokenizer.normalize must be False for '
                       "layout='latentdriver' (that harness feeds raw units)")
    for name in ('fov_length', 'fov_width', 'max_segment_length',
                 'road_width', 'route_point_spacing', 'x_scale', 'y_scale',
                 'size_scale', 'yaw_scale', 'speed_scale', 'id_scale',
                 'route_xy_scale'):
      if not getattr(self, name) > 0:
        raise ValueError(f'tokenizer.{name} must be > 0, '
                         f'got {getattr(self, name)}')
    if self.rdp_epsilon < 0:
      raise ValueError(f'tokenizer.rdp_epsilon must be >= 0, '
                       f'got {self.rdp_epsilon}')
    for name in ('num_road_tokens', 'num_route_tokens', 'num_neighbours',
                 'max_road_segments', 'max_route_segments',
                 'num_route_points'):
      if getattr(self, name) < 1:
        raise ValueError(f'tokenizer.{name} must be >= 1, '
                         f'got {getattr(self, name)}')

  @property
  def num_tokens(self) -> int:
    """Tokens per observation: road + route + neighbours + ego (188)."""
    return (self.num_road_tokens + self.num_route_tokens +
            self.num_neighbours + 1)

  @property
  def num_features(self) -> int:
    """Columns per token: 6, or 7 with the type first ('latentdriver')."""
    return 7 if self.layout == 'latentdriver' else 6

  @property
  def half_fov(self) -> tuple[float, float]:
    return self.fov_length / 2, self.fov_width / 2

  @classmethod
  def for_layout(cls, layout: str = 'default',
                 **overrides) -> 'TokenizerConfig':
    """The defaults of `layout` (one of `LAYOUTS`; '' is 'default'), with
    `overrides` (fields of this class; an unknown one raises, named)."""
    layout = layout or 'default'
    if layout not in LAYOUT_FIELDS:
      raise ValueError(f'TokenizerConfig: unknown layout {layout!r} '
                       f'(expected one of {LAYOUTS})')
    return cls.from_config({'layout': layout, **LAYOUT_FIELDS[layout],
                            **overrides})

  @classmethod
  def from_config(cls, config: Any) -> 'TokenizerConfig':
    """From a `ConfigDict`/mapping (unknown keys are an error), or itself."""
    return config_files.dataclass_from_mapping(cls, config,
                                               'tokenizer config')

  def to_dict(self) -> Mapping[str, Any]:
    return dataclasses.asdict(self)


def require(config: Any, where: str) -> TokenizerConfig:
  """`config`, which the library takes as a `TokenizerConfig` only: an
  entry point converts a ConfigDict once (`TokenizerConfig.from_config`),
  so code below it never converts again.

  Raises:
    TypeError: `config` is anything else; the message names `where`.
  """
  if not isinstance(config, TokenizerConfig):
    raise TypeError(f'{where}: expected a TokenizerConfig, got '
                    f'{type(config).__name__} (convert a config once, at the '
                    'entry point: TokenizerConfig.from_config)')
  return config

