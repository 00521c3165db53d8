"""What a map tells the scenario families: its typed anchors.

A map builder returns its `RoadMap` with anchors, the places the families
put the SDC and its key actors by: a corridor's lanes by reference-line
station, its lane drop, U-turn opening and mid-block crosswalk; a
junction's arms, its inbound and outbound lanes, connectors and walkways.
Everything is in the map's canonical frame (the one it was built in).
Reference indices ("stations") index the corridor's reference line, sampled
every `geometry.SPACING` m.
"""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class Corridor:
  """Lanes of a corridor, indexed by reference-line station.

  `fwd[i]` is the i-th forward lane (0 = next to the centre) as a list of
  `(i0, i1, lane_id)` segments over reference indices; `fwd_offset[i]` its
  lateral offset `[P]`. `bwd` likewise for the opposite direction, whose
  lane xy run from high to low station.
  """

  ref: np.ndarray
  fwd: list
  bwd: list
  fwd_offset: list
  bwd_offset: list
  lane_width: float


@dataclasses.dataclass(frozen=True, kw_only=True)
class MapAnchors:
  """Anchors every map has.

  Attributes:
    chains: lane segment id -> the ids of its lane's segments in driving
      order (a lane splits into segments at junctions).
    side_streets: the `side_streets.SideStreet`s (and driveways) along the
      map's kerbs.
  """

  chains: dict = dataclasses.field(default_factory=dict)
  side_streets: tuple = ()


@dataclasses.dataclass(frozen=True, kw_only=True)
class LaneDrop:
  """The outer forward lane `drop_lane` tapers into `target_lane` (the lane
  beside it, which starts at `end`) over reference indices [start, end]."""

  start: int
  end: int
  drop_lane: int
  target_lane: int


@dataclasses.dataclass(frozen=True, kw_only=True)
class UTurnOpening:
  """A U-turn through a median opening at reference index `station`: the
  connector `lane` (radius `radius` m) leaves the inner forward lane
  `from_lane` and joins the outer backward lane `to_lane`; the median is
  open over the reference indices `opening`."""

  station: int
  opening: tuple
  radius: float
  lane: int
  from_lane: int
  to_lane: int


@dataclasses.dataclass(frozen=True, kw_only=True)
class MidBlockCrosswalk:
  """A zebra crossing at reference index `station`; `walk` holds its two
  walkway lane ids (from the right kerb, from the left one)."""

  station: int
  walk: tuple


@dataclasses.dataclass(frozen=True, kw_only=True)
class CorridorAnchors(MapAnchors):
  """Anchors of `corridor_map`.

  Attributes:
    corridor: the lanes by station.
    bike_lanes: the bike lanes' ids (right kerb first).
    lane_drop: the lane drop (`merge=True`), else None.
    uturn: the U-turn opening (`uturn=True`), else None.
    crosswalk: the mid-block crosswalk (`crosswalk=`), else None.
    edge_offsets: `(right, left)` lateral offsets `[P]` of the road edges.
    parking: per kerb (right, left), `(has a parking strip, lateral offset
      [P] of its parked cars' centres)`.
  """

  corridor: Corridor
  bike_lanes: tuple = ()
  lane_drop: LaneDrop | None = None
  uturn: UTurnOpening | None = None
  crosswalk: MidBlockCrosswalk | None = None
  edge_offsets: tuple
  parking: tuple


@dataclasses.dataclass(frozen=True, kw_only=True)
class ArmSpec:
  """One arm of a junction: a left-turn lane or not, how many through
  lanes in and lanes out, a parking strip or not, its shoulder's width and
  its length (m)."""

  left: bool
  through: int
  out: int
  park: bool
  shoulder: float
  length: float


@dataclasses.dataclass(frozen=True, kw_only=True)
class ArmParking:
  """An arm's parking strips: along the arm's direction `u` (normal `n`),
  parked cars' centres at lateral `inbound` (the inbound side) and
  `outbound`, from `start` to `end` m out of the junction."""

  u: np.ndarray
  n: np.ndarray
  inbound: float
  outbound: float
  start: float
  end: float


@dataclasses.dataclass(frozen=True, kw_only=True)
class IntersectionAnchors(MapAnchors):
  """Anchors of `intersection_map`. Arm `k` points along `k * 90` degrees.

  Attributes:
    arms: the arms, e.g. `(0, 1, 2, 3)`.
    spec: arm -> `ArmSpec`.
    inbound: arm -> the inbound lane segments at the junction (the
      left-turn lane first, when there is one).
    outbound: arm -> the outbound lane segments at the junction.
    connectors: `(arm, turn, source lane)` -> connector lane id.
    stop_dist: the stop lines' distance from the centre (m).
    walk: arm -> its crosswalk's two walkway lane ids (walk 0 from the
      outbound side).
    signalled: traffic lights (else stop signs).
    stem: a T junction's stem arm, else None.
    plan: the signal plan's parameters (signalled), else None.
    half_in: arm -> the road's width on its inbound side (m).
    half_out: arm -> the road's width on its outbound side (m).
    parking: arm -> `ArmParking`, for the arms with parking strips.
  """

  arms: tuple
  spec: dict
  inbound: dict
  outbound: dict
  connectors: dict
  stop_dist: float
  walk: dict
  signalled: bool
  stem: int | None = None
  plan: dict | None = None
  half_in: dict
  half_out: dict
  parking: dict
