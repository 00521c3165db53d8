"""Scene tokenizer settings (PlanT / EasyChauffeur tokens, ConsistencyPlanner).

    python -m cplanner_jax.visualize.tokens RECORD \
        --out docs/tokens_real_scenario.png [--layout latentdriver]
    python benchmarks/tokenize_throughput.py

`get_config()` is the project's default layout; `get_config('latentdriver')`
reproduces the LatentDriver harness' layout (raw units, storage order;
`cplanner_jax/tokenize/layouts.py` lists every difference). This file is the
only place these numbers are written: `cplanner_jax.tokenize.TokenizerConfig`
(the frozen dataclass passed to jitted code) takes its field defaults from
`get_config()`, `TokenizerConfig.for_layout(layout)` is `get_config(layout)`,
and `TokenizerConfig.from_config` converts an edited ConfigDict.
"""

import math

import ml_collections


def get_config(layout: str = 'default') -> ml_collections.ConfigDict:
  config = ml_collections.ConfigDict()
  config.layout = layout or 'default'

  # Field of view in the ego frame (docs/PAPER.md): x in [-40, 40], y in [-10, 10]
  # m, borders inside.
  config.fov_length = 80.0
  config.fov_width = 20.0

  # Tokens: N_rd road, N_rt route, N_neighbor neighbours (+ 1 ego) = 188.
  config.num_road_tokens = 40
  config.num_route_tokens = 20
  config.num_neighbours = 127

  # Rectangles: RDP tolerance (m), split length (m), road width (m).
  config.rdp_epsilon = 0.5
  config.max_segment_length = 10.0
  config.road_width = 0.5
  # Static padding per scenario: LatentDriver stores 1000 road segments; the
  # route of a 9.1 s log needs < 128 (<= 90 segments + 1 per 10 m).
  config.max_road_segments = 1000
  config.max_route_segments = 128

  # S_route: 20 points every 2 m of logged arc length from the ego's
  # projection (40 m, the FOV's front half).
  config.num_route_points = 20
  config.route_point_spacing = 2.0

  # Normalisation of the default layout (feature / scale):
  #   x / 40, y / 10 (FOV half extents), w, h / 10 (max segment length),
  #   yaw / pi (rad), speed / 30 (IDM desired speed, m/s), id / 100,
  #   S_route x, y / 40 (its span).
  config.normalize = True
  config.x_scale = 40.0
  config.y_scale = 10.0
  config.size_scale = 10.0
  config.yaw_scale = math.pi
  config.speed_scale = 30.0
  config.id_scale = 100.0
  config.route_xy_scale = 40.0

  if config.layout == 'latentdriver':
    # That harness feeds raw m / deg / m/s (docs/LATENTDRIVER.md).
    config.normalize = False
  elif config.layout != 'default':
    raise ValueError('cplanner_jax.configs.tokenizer: unknown layout '
                     f"{layout!r} (expected 'default' or 'latentdriver')")
  return config
