"""Map generation: WOMD semantics of road edges, lanes, lines and lights."""

import numpy as np
import pytest
import shapely

from cplanner_jax.data.datatypes import MapType
from cplanner_jax.scenarios import assemble, lane_graph, maps, polyline


def _maps():
  rng = np.random.default_rng(3)
  return {
      'straight': maps.corridor_map(rng, n_fwd=3, n_bwd=2),
      'curved_median': maps.corridor_map(rng, curved=True, median_width=3.0),
      'uturn': maps.corridor_map(rng, n_fwd=2, n_bwd=2, median_width=4.0,
                                 uturn=True),
      'merge': maps.corridor_map(rng, n_fwd=2, n_bwd=0, merge=True),
      'four_way_signal': maps.intersection_map(rng),
      't_stop': maps.intersection_map(rng, arms=(0, 2, 3), signalled=False),
      'mid_block_crosswalk': maps.corridor_map(rng, n_fwd=2, n_bwd=1,
                                               crosswalk=0.5),
      'side_streets': maps.corridor_map(rng, length=480.0, n_fwd=2, n_bwd=2,
                                        parking=(True, True),
                                        bike=(True, True), side_streets=True),
      'side_streets_curved_median': maps.corridor_map(
          rng, length=480.0, curved=True, median_width=3.0,
          side_streets=True),
      'junction_network': maps.intersection_map(rng, arm_length=190.0,
                                                side_streets=True),
  }


MAPS = _maps()


@pytest.mark.parametrize('name', sorted(MAPS))
def test_road_lies_left_of_every_edge(name):
  """A point 0.4 m left of each edge segment is on the drivable area, one
  0.4 m right is not: the off-road sign convention of docs/WAYMAX.md."""
  road_map = MAPS[name]
  area = road_map.area
  shapely.prepare(area)
  left_in, right_out, total = 0, 0, 0
  for kind, xy in road_map.edges:
    assert kind in MapType.ROAD_EDGES
    mid = (xy[1:] + xy[:-1]) / 2
    d = np.diff(xy, axis=0)
    d /= np.linalg.norm(d, axis=-1, keepdims=True)
    normal = np.stack([-d[:, 1], d[:, 0]], -1)
    left_in += shapely.contains_xy(area, *(mid + 0.4 * normal).T).sum()
    right_out += (~shapely.contains_xy(area, *(mid - 0.4 * normal).T)).sum()
    total += len(mid)
  # Only segments within 0.4 m of a corner/cap may disagree.
  assert left_in >= 0.99 * total
  assert right_out >= 0.99 * total


@pytest.mark.parametrize('name', sorted(MAPS))
def test_lanes_inside_drivable_area_and_bounded(name):
  road_map = MAPS[name]
  area = road_map.area.buffer(1e-6)
  edges = shapely.MultiLineString([xy for _, xy in road_map.edges])
  for lane in road_map.lanes.values():
    if lane.kind != 'drive':
      continue
    assert shapely.contains_xy(area, *lane.xy.T).all(), lane.id
    # Lanes keep half a lane clear of every road edge; junction connectors
    # (which may shift across lanes) at least a car's half width + 0.15 m.
    dist = shapely.distance(shapely.points(lane.xy), edges)
    connectors = (set(road_map.anchors.connectors.values()) if isinstance(
        road_map.anchors, maps.IntersectionAnchors) else set())
    is_turn = lane.id in connectors or lane.turn != 'straight'
    clearance = 1.15 if is_turn else 1.5
    assert dist.min() > clearance, (lane.id, lane.turn, dist.min())
    k = np.abs(polyline.curvature(lane.xy))
    assert k.max() <= 0.3, (lane.id, k.max())


def test_median_edges_and_uturn_connector():
  road_map = MAPS['uturn']
  kinds = {k for k, _ in road_map.edges}
  assert kinds == {MapType.ROAD_EDGE_BOUNDARY, MapType.ROAD_EDGE_MEDIAN}
  uturn = road_map.lanes[road_map.anchors.uturn.lane]
  h = polyline.headings(uturn.xy)
  assert abs(abs(h[-1] - h[0]) - np.pi) < 0.12  # turns around
  assert road_map.anchors.uturn.to_lane in uturn.successors


def test_roadgraph_sampling_and_direction():
  road_map = MAPS['four_way_signal']
  rg = assemble.roadgraph_points(road_map, 20_000)
  valid = rg.valid
  x, y, ids = rg.x[valid], rg.y[valid], rg.ids[valid]
  same = ids[1:] == ids[:-1]
  step = np.hypot(np.diff(x), np.diff(y))[same]
  assert step.max() <= 0.5 + 1e-3
  # dir is the unit vector towards the next point of the same polyline.
  dx, dy = rg.dir_x[valid][:-1][same], rg.dir_y[valid][:-1][same]
  np.testing.assert_allclose(np.hypot(dx, dy), 1.0, atol=1e-5)
  np.testing.assert_allclose(dx * step, np.diff(x)[same], atol=1e-3)
  types = set(rg.types[valid].tolist())
  assert {MapType.LANE_SURFACE_STREET, MapType.ROAD_EDGE_BOUNDARY,
          MapType.CROSSWALK, MapType.ROAD_LINE_SOLID_DOUBLE_YELLOW,
          MapType.ROAD_LINE_BROKEN_SINGLE_WHITE} <= types
  assert (rg.x[~valid] == -1).all() and not rg.valid[valid.sum():].any()


def test_traffic_lights_control_roadgraph_lanes():
  road_map = MAPS['four_way_signal']
  rg = assemble.roadgraph_points(road_map, 20_000)
  tl = assemble.traffic_lights(road_map, 16)
  lane_ids = set(rg.ids[rg.valid & (rg.types == MapType.LANE_SURFACE_STREET)]
                 .tolist())
  assert tl.valid.any(1).sum() >= 4
  for k in np.nonzero(tl.valid[:, 0])[0]:
    assert int(tl.lane_ids[k, 0]) in lane_ids
  states = set(tl.state[tl.valid].tolist())
  assert states <= {4, 5, 6}
  # Conflicting approaches are never green together.
  arms = road_map.anchors.inbound
  light_arm = {road_map.lanes[l].light: k for k, ls in arms.items()
               for l in ls}
  go = tl.state == 6
  for a in np.nonzero(tl.valid[:, 0])[0]:
    for b in np.nonzero(tl.valid[:, 0])[0]:
      if (light_arm[a] - light_arm[b]) % 2:
        assert not (go[a] & go[b]).any()


def test_stop_signs_on_stop_controlled_approaches():
  road_map = MAPS['t_stop']
  stem = road_map.anchors.stem
  assert len(road_map.stop_signs) == 1
  assert all(road_map.lanes[l].stop_sign for l in road_map.anchors.inbound[stem])
  major = [l for k in road_map.anchors.inbound if k != stem
           for l in road_map.anchors.inbound[k]]
  assert not any(road_map.lanes[l].stop_sign for l in major)


def test_conflicts_found_between_crossing_connectors():
  road_map = maps.finalize(MAPS['four_way_signal'])
  conn = road_map.anchors.connectors
  left = [c for (k, t, _), c in conn.items() if k == 0 and t == 'left'][0]
  oncoming = [c for (k, t, _), c in conn.items() if k == 2 and
              t == 'straight']
  kinds = {(c.lane_b, c.kind) for c in road_map.conflicts if c.lane_a == left}
  assert any((o, lane_graph.CROSS) in kinds for o in oncoming)
  # Parallel corridor lanes never conflict.
  corridor = maps.finalize(MAPS['straight'])
  assert corridor.conflicts == []


def test_mid_block_crosswalk_spans_the_road_and_crosses_every_lane():
  road_map = maps.finalize(MAPS['mid_block_crosswalk'])
  (polygon,) = road_map.crosswalks
  assert polygon.shape == (4, 2)
  walks = road_map.anchors.crosswalk.walk
  corridor = road_map.anchors.corridor
  lanes = [l for segs in corridor.fwd + corridor.bwd for _, _, l in segs]
  for walk in walks:
    assert road_map.lanes[walk].kind == 'walk'
    crossed = {c.lane_b for c in road_map.conflicts if c.lane_a == walk and
               c.kind == lane_graph.CROSS}
    assert set(lanes) <= crossed
  # The walkway runs kerb to kerb: both ends lie off the drivable area.
  for end in road_map.lanes[walks[0]].xy[[0, -1]]:
    assert not road_map.area.contains(shapely.geometry.Point(end))


@pytest.mark.parametrize('name', ['side_streets', 'side_streets_curved_median',
                                  'junction_network'])
def test_side_streets_join_the_lane_graph(name):
  """Each side street is a stop-controlled T junction: its inbound lane
  stops at a sign and turns onto the main road's lanes, its outbound lane is
  reached by turns from them; medians leave right turns only. The main
  road's lanes split into segments that succeed each other."""
  road_map = MAPS[name]
  lanes, chains = road_map.lanes, road_map.anchors.chains
  streets = [st for st in road_map.anchors.side_streets
             if st.kind == 'street']
  assert streets and any(st.kind == 'driveway'
                         for st in road_map.anchors.side_streets)
  assert len(road_map.stop_signs) >= len(streets)
  shapely.prepare(road_map.area)
  median = not isinstance(road_map.anchors, maps.CorridorAnchors) or any(
      kind == MapType.ROAD_EDGE_MEDIAN for kind, _ in road_map.edges)
  for st in streets:
    inbound = lanes[st.inbound]
    assert inbound.stop_sign
    turns_out = [lanes[t] for t in inbound.successors]
    turns_in = [lanes[t] for t in lanes if st.outbound in lanes[t].successors]
    assert {t.turn for t in turns_out} == {t.turn for t in turns_in}
    assert {t.turn for t in turns_out} == ({'right'} if median else
                                           {'right', 'left'})
    for turn in turns_out:
      assert turn.priority == 0
      assert turn.successors[0] in chains
    for turn in turns_in:
      assert turn.successors == [st.outbound]
      assert [t.id for t in turns_in if t.id in lanes[
          [p for p in chains if turn.id in lanes[p].successors][0]
      ].successors] == [turn.id]
    # The kerb opens onto it: its centre line lies on the drivable area.
    assert shapely.contains_xy(road_map.area.buffer(1e-6),
                               *st.centre_line.T).all()
  for chain in chains.values():
    for a, b in zip(chain[:-1], chain[1:]):
      assert b in lanes[a].successors
      np.testing.assert_allclose(lanes[a].xy[-1], lanes[b].xy[0], atol=1e-9)
  assert max(len(c) for c in chains.values()) >= 3


def test_a_map_over_the_padding_keeps_the_points_near_the_sdc():
  """A generated map with more points than the padding is cut around the
  SDC's path, as a real map read is; without a path it is an error."""
  road_map = MAPS['side_streets']
  full = assemble.roadgraph_points(road_map, 40_000)
  num = int(np.asarray(full.valid).sum())
  path = np.stack([np.linspace(100.0, 160.0, 61), np.full(61, -5.0)], -1)
  cut = assemble.roadgraph_points(road_map, num // 2, sdc_path_xy=path,
                                  keep_radius=40.0)
  assert np.asarray(cut.valid).all()
  xy = np.stack([np.asarray(cut.x), np.asarray(cut.y)], -1)
  full_xy = np.stack([np.asarray(full.x), np.asarray(full.y)], -1)[
      np.asarray(full.valid)]
  near = lambda p: np.min(np.linalg.norm(p[:, None] - path[None], axis=-1),
                          axis=1)
  # Every point within 40 m of the path is kept, the farthest are not.
  assert (near(full_xy) <= 40.0).sum() <= num // 2
  assert near(xy).max() < near(full_xy).max()
  kept = {tuple(p) for p in np.round(xy, 3).tolist()}
  assert all(tuple(p) in kept for p in
             np.round(full_xy[near(full_xy) <= 40.0], 3).tolist())
  with pytest.raises(ValueError, match='no SDC path'):
    assemble.roadgraph_points(road_map, num // 2)
