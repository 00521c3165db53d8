"""Procedural road maps with WOMD semantics (host NumPy + shapely).

Every map is built in a canonical frame from a `np.random.Generator`:
  * `corridor_map` (`corridor.py`): a multi-lane road, straight or curved,
    optionally divided by a median with a U-turn opening, optionally with
    a lane drop (merge), parking shoulders, bike lanes and a mid-block
    crosswalk.
  * `intersection_map` (`intersection.py`): a 4-way or T junction of
    straight arms, with dedicated left-turn lanes, crosswalks, and either
    traffic lights (phases over the whole log) or stop signs.
Both can meet side streets and driveways along their kerbs
(`side_streets.py`). A map is a `RoadMap` (`road_map.py`) whose typed
`anchors` (`anchors.py`) tell the scenario families where to put their
actors; `geometry.py` holds the plane geometry the builders share (road
edges with the road to their left, the off-road metric's convention).
"""

from cplanner_jax.scenarios.maps.anchors import (ArmParking, ArmSpec, Corridor,
                                                 CorridorAnchors,
                                                 IntersectionAnchors, LaneDrop,
                                                 MapAnchors, MidBlockCrosswalk,
                                                 UTurnOpening)
from cplanner_jax.scenarios.maps.corridor import (BIKE_LANE_WIDTH,
                                                  BIKE_SPEED_LIMIT,
                                                  CROSSWALK_WIDTH, MERGE_TAPER,
                                                  corridor_map)
from cplanner_jax.scenarios.maps.geometry import SPACING, smoothstep
from cplanner_jax.scenarios.maps.intersection import intersection_map
from cplanner_jax.scenarios.maps.road_map import (LaneBook, RoadMap,
                                                  TrafficLight, finalize)
from cplanner_jax.scenarios.maps.side_streets import (
    SIDE_STREET_PARKING_WIDTH, SideStreet)

__all__ = [
    'ArmParking', 'ArmSpec', 'BIKE_LANE_WIDTH', 'BIKE_SPEED_LIMIT',
    'CROSSWALK_WIDTH', 'Corridor', 'CorridorAnchors', 'IntersectionAnchors',
    'LaneBook', 'LaneDrop', 'MERGE_TAPER', 'MapAnchors', 'MidBlockCrosswalk',
    'RoadMap', 'SIDE_STREET_PARKING_WIDTH', 'SPACING', 'SideStreet',
    'TrafficLight', 'UTurnOpening', 'corridor_map', 'finalize',
    'intersection_map', 'smoothstep',
]
