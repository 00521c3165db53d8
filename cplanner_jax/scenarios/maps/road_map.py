"""A generated map (`RoadMap`), its lane numbering and its conflict zones."""

from __future__ import annotations

import dataclasses

import numpy as np
from shapely import affinity

from cplanner_jax.data import libm
from cplanner_jax.scenarios import lane_graph
from cplanner_jax.scenarios.maps import anchors as anchors_lib


@dataclasses.dataclass
class TrafficLight:
  """One signal head: controls the lane `lane_id` at its stop point `xy`."""

  lane_id: int
  xy: np.ndarray
  states: np.ndarray  # [num_sim_steps] int, starting at the first sim step


@dataclasses.dataclass
class RoadMap:
  """A generated map. Lanes of kind 'walk' are pedestrian paths (not drawn).

  Attributes:
    lanes: id -> Lane.
    lines: list of `(MapType, [P, 2])` painted road lines.
    edges: list of `(MapType, [P, 2])` road edges (15 boundary, 16 median).
    crosswalks: list of `[P, 2]` closed polygons (type 18).
    stop_signs: list of `[2]` positions (type 17).
    lights: traffic lights (at most 16).
    area: shapely drivable area (canonical frame until `transform`).
    anchors: what the scenario families place their actors by
      (`CorridorAnchors` or `IntersectionAnchors`), in the canonical frame.
    conflicts: the lanes' conflict zones (`finalize`).
    routes: cache of lane-sequence routes (`agents.lane_route`), canonical
      frame only (not carried over by `transform`).
    frame: `(yaw, shift)` of `transform`, None in the canonical frame.
  """

  lanes: dict
  lines: list
  edges: list
  crosswalks: list
  stop_signs: list
  lights: list
  area: object
  anchors: anchors_lib.MapAnchors
  conflicts: list = dataclasses.field(default_factory=list)
  routes: dict = dataclasses.field(default_factory=dict, repr=False)
  frame: tuple | None = None

  def transform(self, yaw: float, shift) -> 'RoadMap':
    """Rotates by `yaw` about the origin, then translates by `shift`."""
    c, s = libm.cos(yaw), libm.sin(yaw)
    rot = np.array([[c, -s], [s, c]])
    shift = np.asarray(shift, np.float64)
    f = lambda xy: np.asarray(xy) @ rot.T + shift
    lanes = {}
    for k, lane in self.lanes.items():
      lanes[k] = dataclasses.replace(lane, xy=f(lane.xy))
    lights = [dataclasses.replace(l, xy=f(l.xy)) for l in self.lights]
    area = affinity.translate(
        affinity.rotate(self.area, yaw, origin=(0, 0), use_radians=True),
        *shift)
    return RoadMap(lanes=lanes, lines=[(t, f(p)) for t, p in self.lines],
                   edges=[(t, f(p)) for t, p in self.edges],
                   crosswalks=[f(p) for p in self.crosswalks],
                   stop_signs=[f(p) for p in self.stop_signs], lights=lights,
                   area=area, anchors=self.anchors, conflicts=self.conflicts,
                   frame=(yaw, shift))


class LaneBook:
  """The lanes of a map under construction, numbered from 1 in the order
  they are added (the roadgraph ids, so the order is part of the output).
  `defaults` are the map's `Lane` fields (speed limit, freeway) that a lane
  takes unless `add` is given its own."""

  def __init__(self, **defaults):
    self.lanes = {}
    self._defaults = defaults

  def add(self, xy, **kw) -> int:
    lane_id = len(self.lanes) + 1
    self.lanes[lane_id] = lane_graph.Lane(lane_id, np.asarray(xy, np.float64),
                                          **{**self._defaults, **kw})
    return lane_id


def finalize(road_map: RoadMap) -> RoadMap:
  """Computes the conflict zones of the map's lanes."""
  road_map.conflicts = lane_graph.find_conflicts(road_map.lanes)
  return road_map
