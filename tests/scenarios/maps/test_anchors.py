"""The typed anchors a map hands the scenario families."""

import dataclasses

import numpy as np
import pytest

from cplanner_jax.scenarios import maps


def _corridor(**kw):
  return maps.corridor_map(np.random.default_rng(3), **kw)


def test_corridor_anchors_of_a_plain_road():
  road_map = _corridor(n_fwd=2, n_bwd=1, parking=(True, False))
  anchors = road_map.anchors
  assert isinstance(anchors, maps.CorridorAnchors)
  assert (anchors.lane_drop, anchors.uturn, anchors.crosswalk) == (
      None, None, None)
  corridor = anchors.corridor
  assert len(corridor.fwd) == 2 and len(corridor.bwd) == 1
  segments = [l for segs in corridor.fwd + corridor.bwd for _, _, l in segs]
  assert set(anchors.chains) == set(segments)
  for lane_id, chain in anchors.chains.items():
    assert lane_id in chain
    for a, b in zip(chain[:-1], chain[1:]):
      assert b in road_map.lanes[a].successors
  num = len(corridor.ref)
  right, left = anchors.edge_offsets
  assert right.shape == left.shape == (num,) and (right < left).all()
  (has_right, lateral_right), (has_left, _) = anchors.parking
  assert has_right and not has_left
  np.testing.assert_allclose(lateral_right, right + 1.3)


def test_lane_drop_anchor():
  road_map = _corridor(n_fwd=2, n_bwd=0, merge=True)
  drop = road_map.anchors.lane_drop
  assert isinstance(drop, maps.LaneDrop)
  assert 0 < drop.start < drop.end < len(road_map.anchors.corridor.ref)
  assert road_map.lanes[drop.drop_lane].priority == 0
  assert drop.target_lane in road_map.lanes[drop.drop_lane].successors
  beside = road_map.anchors.corridor.fwd[-2]
  assert (drop.end, drop.target_lane) in [(i0, l) for i0, _, l in beside]


def test_uturn_anchor():
  road_map = _corridor(n_fwd=2, n_bwd=2, median_width=4.0, uturn=True)
  opening = road_map.anchors.uturn
  assert isinstance(opening, maps.UTurnOpening)
  lanes = road_map.lanes
  assert lanes[opening.lane].turn == 'uturn'
  assert opening.lane in lanes[opening.from_lane].successors
  assert opening.to_lane in lanes[opening.lane].successors
  assert opening.opening[0] < opening.station < opening.opening[1]
  assert opening.radius > 4.0 / 2


def test_mid_block_crosswalk_anchor():
  road_map = _corridor(n_fwd=1, n_bwd=1, crosswalk=0.5)
  zebra = road_map.anchors.crosswalk
  assert isinstance(zebra, maps.MidBlockCrosswalk)
  assert zebra.station == int(len(road_map.anchors.corridor.ref) * 0.5)
  assert len(zebra.walk) == 2
  assert all(road_map.lanes[w].kind == 'walk' for w in zebra.walk)


def test_intersection_anchors():
  road_map = maps.intersection_map(np.random.default_rng(3), arms=(0, 2, 3),
                                   signalled=False, side_streets=True)
  anchors = road_map.anchors
  assert isinstance(anchors, maps.IntersectionAnchors)
  assert anchors.arms == (0, 2, 3) and anchors.stem == 3
  assert not anchors.signalled and anchors.plan is None
  lanes = road_map.lanes
  for k in anchors.arms:
    assert isinstance(anchors.spec[k], maps.ArmSpec)
    assert len(anchors.inbound[k]) == anchors.spec[k].through + (
        anchors.spec[k].left)
    assert len(anchors.outbound[k]) == anchors.spec[k].out
    for lane_id in anchors.inbound[k]:
      # Inbound segments end at the stop line (the arm's samples reach it
      # to within their spacing).
      end = lanes[lane_id].xy[-1]
      u = np.array([np.cos(k * np.pi / 2), np.sin(k * np.pi / 2)])
      assert 0.0 <= float(end @ u) - anchors.stop_dist < maps.SPACING
      assert anchors.chains[lane_id][-1] == lane_id
    assert all(lanes[w].kind == 'walk' for w in anchors.walk[k])
    assert (k in anchors.parking) == anchors.spec[k].park
  for (k, turn, src), connector in anchors.connectors.items():
    assert src in anchors.inbound[k]
    assert lanes[connector].turn == turn
    assert connector in lanes[src].successors
  assert anchors.side_streets and all(
      isinstance(st, maps.SideStreet) for st in anchors.side_streets)


def test_signalled_intersection_records_its_plan():
  road_map = maps.intersection_map(np.random.default_rng(4))
  anchors = road_map.anchors
  assert anchors.signalled and anchors.stem is None
  assert set(anchors.plan) == {'green', 'offset', 'cycle'}
  lit = {lights.lane_id for lights in road_map.lights}
  assert {l for k in anchors.arms for l in anchors.inbound[k]} <= lit


def test_anchors_are_frozen_and_survive_transform():
  road_map = _corridor(n_fwd=1, n_bwd=1)
  with pytest.raises(dataclasses.FrozenInstanceError):
    road_map.anchors.lane_drop = None
  assert not hasattr(road_map, 'info')
  moved = road_map.transform(0.5, (10.0, -3.0))
  assert moved.anchors is road_map.anchors  # canonical frame, unchanged
  assert road_map.frame is None and moved.frame[0] == 0.5
