"""The two token layouts: type codes, slot order and columns.

Default layout (this project), 188 tokens x 6 features:
  slots   road (40) | route (20) | neighbours (127) | ego (1)
  road, route: [x, y, w, h, yaw, id]       (w across, h along the heading)
  neighbour, ego: [x, y, w, h, yaw, speed] (w = width, h = length)
  all in the ego frame at the SDC's current *simulated* pose; yaw in rad,
  wrapped to [-pi, pi); with `normalize` each column is divided by its scale
  (x / 40, y / 10, w and h / 10, yaw / pi, id / 100, speed / 30).
  Road, route and neighbours are cropped to the FOV (by centre, borders
  inside) and picked nearest-first by centre distance to the ego (ties: the
  lower storage index first); masked tokens are all zero with type PADDING.
  Types: `TokenType` below, neighbours typed by object class.

'latentdriver' layout (github: Sephirex-X/LatentDriver, `docs/LATENTDRIVER.md`),
188 tokens x 7 columns [type, 6 features]:
  slots   route (20) | objects (128, dataset order, the SDC included) |
          road (40)
  types   `LatentDriverType`: 1 route, 2 object (every class), 3 road,
          4 ego (at the SDC's slot, features (0, 0, width, length, 0, speed)),
          0 padding (an all-zero row).
  units   raw: m, deg, m/s. Road, route and object yaw = yaw - ego yaw
          of the stored yaws, in degrees, *not wrapped* (so e.g. 215 or
          -345 occur), as the harness's own output on a real scenario
          shows (issue 11).
  static  polyline points (road and route) rounded to 1 cm in float32,
          then RDP with the classic infinite-line distance (`static.py`).
  crop    objects and road by the FOV (borders inside); route not cropped
          (its first 20 stored rectangles); road: the harness keeps the
          *last* 40 in-FOV rectangles in storage order when more are in view,
          and otherwise fills up with the first empty rows, all in storage
          order.

Differences, default vs 'latentdriver', and why the default differs:
  * road beyond 40: nearest 40 by distance, not storage order (known bug);
  * route: valid log frames only, not all 91 (known bug: jumps to (-1, -1));
    FOV-cropped and nearest-first like the road, not the first 20;
  * ego width: this scenario's SDC (the harness took it from another
    scenario of its preprocessing batch, which cannot be reproduced: the
    'latentdriver' layout also uses this scenario's width);
  * every road polyline is used (the harness skips the last id), split into
    contiguous valid runs; ids consecutive after splitting;
  * a separate boolean mask, and neighbours typed by class;
  * normalised features, yaw in rad;
  * every yaw (road, route, neighbours) wrapped to [-pi, pi): an angle has
    one value (the harness feeds object yaw - ego yaw unwrapped, so the
    same heading reads 15 or -345 deg);
  * RDP measures the distance to the *segment* (GEOS, shapely-identical),
    not to the infinite line through its end points (the harness's classic
    Douglas-Peucker): a point beyond a chord's end that is near the line
    but far from the segment is kept (on the real WOMD record the harness
    distance keeps other vertices on 6 road polylines, a different number
    of them on 4, and 511 road rectangles instead of 510);
  * coordinates are not rounded (the harness rounds road and route points
    to 1 cm with `np.round` on float32, whose ties differ from float64).
Neither layout models the harness' unmasked ego-width quirk or its
"sum of the row == 0 means padding" test beyond what the masks give.
"""

from __future__ import annotations

import numpy as np

from cplanner_jax.data.datatypes import ObjectType


class TokenType:
  """Default layout token types."""

  PADDING = 0
  ROAD = 1
  ROUTE = 2
  VEHICLE = 3
  PEDESTRIAN = 4
  CYCLIST = 5
  OTHER = 6  # WOMD 'unset' and 'other' objects
  EGO = 7
  NUM_TYPES = 8
  NAMES = {0: 'padding', 1: 'road', 2: 'route', 3: 'vehicle',
           4: 'pedestrian', 5: 'cyclist', 6: 'other', 7: 'ego'}


# Neighbour token type for each WOMD `ObjectType` value (index).
OBJECT_TO_TOKEN_TYPE = np.array([
    TokenType.OTHER,       # ObjectType.UNSET
    TokenType.VEHICLE,     # ObjectType.VEHICLE
    TokenType.PEDESTRIAN,  # ObjectType.PEDESTRIAN
    TokenType.CYCLIST,     # ObjectType.CYCLIST
    TokenType.OTHER,       # ObjectType.OTHER
], np.int32)
assert len(OBJECT_TO_TOKEN_TYPE) == len(ObjectType.NAMES)


# The speed column of neighbour and ego rows, in both layouts' feature
# columns ([x, y, w, h, yaw, speed]; 'latentdriver' puts its type first).
SPEED_COLUMN = 5


class LatentDriverType:
  """'latentdriver' layout token types (its column 0)."""

  PADDING = 0
  ROUTE = 1
  OBJECT = 2
  ROAD = 3
  EGO = 4
  NUM_TYPES = 5
  NAMES = {0: 'padding', 1: 'route', 2: 'object', 3: 'road', 4: 'ego'}


def slots(config) -> dict[str, slice]:
  """Token index ranges of each group, in the layout's order."""
  if config.layout == 'latentdriver':
    sizes = (('route', config.num_route_tokens),
             ('objects', config.num_neighbours + 1),
             ('road', config.num_road_tokens))
  else:
    sizes = (('road', config.num_road_tokens),
             ('route', config.num_route_tokens),
             ('neighbours', config.num_neighbours), ('ego', 1))
  out, start = {}, 0
  for name, size in sizes:
    out[name] = slice(start, start + size)
    start += size
  return out
