"""The privileged traffic model on hand-built lanes."""

import numpy as np

from cplanner_jax.scenarios import behaviours, lane_graph, maps, polyline, traffic


def _straight(y, length=200.0, heading=0.0, start=(0.0, 0.0)):
  return polyline.from_curvature([start[0], y + start[1]], heading, [length],
                                 [0.0])


def _map(lanes):
  road_map = maps.RoadMap(lanes={l.id: l for l in lanes}, lines=[], edges=[],
                          crosswalks=[], stop_signs=[], lights=[], area=None,
                          anchors=maps.MapAnchors())
  return maps.finalize(road_map)


def _agent(route, s0, v0, v_desired, **kw):
  return traffic.Agent(kind='vehicle', length=4.5, width=2.0, height=1.6,
                       route=route, s0=s0, v0=v0, v_desired=v_desired, **kw)


def test_follower_stops_behind_stopped_car():
  lane = lane_graph.Lane(1, _straight(0.0))
  road_map = _map([lane])
  route = traffic.route_from_lanes(road_map.lanes, [1])
  agents = [_agent(route, 10.0, 12.0, 12.0),
            _agent(route, 80.0, 0.0, 0.0, frozen=True)]
  out = traffic.simulate(agents, road_map, 150)
  gap = out.s[:, 1] - out.s[:, 0] - 4.5
  assert gap.min() > 0.5           # never collides
  assert out.v[-1, 0] < 0.05       # comes to a stop
  assert gap[-1] < 6.0             # close behind (IDM standstill gap ~2 m)
  accel = np.diff(out.v[:, 0]) / 0.1
  assert accel.min() >= -traffic.MAX_BRAKE - 1e-9


def test_lower_priority_crossing_agent_yields():
  # Two lanes crossing at (100, 0); the priority lane is 'main'.
  main = lane_graph.Lane(1, _straight(0.0), priority=2)
  side = lane_graph.Lane(2, polyline.from_curvature([100.0, -100.0],
                                                    np.pi / 2, [200.0], [0.0]),
                         priority=0)
  road_map = _map([main, side])
  assert any(c.kind == lane_graph.CROSS for c in road_map.conflicts)
  r_main = traffic.route_from_lanes(road_map.lanes, [1])
  r_side = traffic.route_from_lanes(road_map.lanes, [2])
  # Both would reach the crossing at about the same time (~6 s).
  agents = [_agent(r_main, 30.0, 12.0, 12.0),
            _agent(r_side, 40.0, 10.0, 10.0, t_gap=3.0)]
  out = traffic.simulate(agents, road_map, 150)
  # The main car passes the crossing first; the side car waits for it.
  t_main = np.argmax(out.s[:, 0] > 100.0 + 2.25)
  t_side = np.argmax(out.s[:, 1] > 100.0 - 2.25 - 1.0)
  assert t_main < t_side
  xy0, _ = r_main.at(out.s[:, 0])
  xy1, _ = r_side.at(out.s[:, 1])
  assert np.linalg.norm(xy0 - xy1, axis=-1).min() > 2.5


def test_lane_change_route_blends_onto_target():
  a = lane_graph.Lane(1, _straight(0.0))
  b = lane_graph.Lane(2, _straight(3.6))
  road_map = _map([a, b])
  ra = traffic.route_from_lanes(road_map.lanes, [1])
  rb = traffic.route_from_lanes(road_map.lanes, [2])
  lc = traffic.lane_change_route(ra, rb, 50.0, 30.0)
  assert np.abs(lc.xy[lc.s < 49.0, 1]).max() < 1e-9
  np.testing.assert_allclose(lc.xy[lc.s > 81.0, 1], 3.6, atol=1e-6)
  assert np.abs(lc.curvature()).max() < 0.05
  # Both lanes are occupied during the blend.
  during = (lc.s > 55) & (lc.s < 75)
  assert (lc.lane1[during] == 1).all() and (lc.lane2[during] == 2).all()


def test_entering_vehicles_arrive_over_time_behind_a_queue():
  """`spawn_entering`: vehicles start before their route (s < 0, i.e. not yet
  on the map), enter at least 2 s apart and queue behind a stopped car
  without closing up on whoever is ahead."""
  from cplanner_jax.scenarios import agents as agents_lib
  lane = lane_graph.Lane(1, _straight(0.0, length=150.0))
  road_map = _map([lane])
  route = traffic.route_from_lanes(road_map.lanes, [1])
  agents = [_agent(route, 60.0, 0.0, 0.0, frozen=True)]
  agents_lib.spawn_entering(np.random.default_rng(0), road_map, agents, [1],
                            density=8.0, speed=12.0, horizon=11.0)
  entering = agents[1:]
  assert len(entering) >= 2
  assert all(a.s0 < 0 and a.v0 > 8.0 for a in entering)
  out = traffic.simulate(agents, road_map, 300)
  entry_steps = [int(np.argmax(out.s[:, i] > 0.0))
                 for i in range(1, len(agents))]
  assert entry_steps[0] >= 15                  # none is on the map at t=0
  assert min(np.diff(entry_steps)) >= 20       # >= 2 s apart
  lengths = np.array([a.length for a in agents])
  gaps = (out.s[:, :-1] - out.s[:, 1:] -
          (lengths[:-1] + lengths[1:]) / 2)     # each behind the previous
  assert gaps.min() > 0.5
  assert out.v[-1, 1:].max() < 0.1             # all queued at the end


def test_stop_sign_holds_until_stopped_then_releases():
  lane = lane_graph.Lane(1, _straight(0.0, length=60.0), successors=[2],
                         stop_sign=True)
  after = lane_graph.Lane(2, _straight(0.0, length=100.0, start=(60.0, 0.0)))
  road_map = _map([lane, after])
  route = traffic.route_from_lanes(road_map.lanes, [1, 2])
  out = traffic.simulate([_agent(route, 10.0, 10.0, 12.0)], road_map, 200)
  front = out.s[:, 0] + 4.5 / 2
  at_line = front > 60.0 - behaviours.STOP_REACH
  # It comes to rest before the line ...
  stopped = np.nonzero(at_line & (out.v[:, 0] < behaviours.STOP_SPEED))[0]
  assert len(stopped) and front[:stopped[0]].max() < 60.0
  # ... and then drives on through the junction.
  assert front[-1] > 80.0 and out.v[-1, 0] > 3.0


def test_a_new_behaviour_is_a_new_function():
  lane = lane_graph.Lane(1, _straight(0.0))
  road_map = _map([lane])
  route = traffic.route_from_lanes(road_map.lanes, [1])
  wall = 70.0

  def wall_ahead(plan, state):
    del plan
    # A virtual stopped lead at `wall` for agent 0 only.
    return behaviours.Constraints.virtual_stops(
        np.array([0]), np.array([wall - state.front[0]]), np.array([-1]))

  agents = [_agent(route, 10.0, 10.0, 12.0), _agent(route, 5.0, 10.0, 12.0)]
  free = traffic.simulate(agents, road_map, 150)
  walled = traffic.simulate(agents, road_map, 150, behaviours_used=(
      *behaviours.BEHAVIOURS, wall_ahead))
  assert free.s[-1, 0] + 4.5 / 2 > wall + 50.0
  assert walled.s[:, 0].max() + 4.5 / 2 < wall
  assert walled.v[-1, 0] < 0.05
  # The follower now queues behind agent 0 without touching it.
  assert (walled.s[:, 0] - walled.s[:, 1]).min() > 4.5


def test_a_hold_keeps_an_agent_behind_its_line_for_its_steps_only():
  lane = lane_graph.Lane(1, _straight(0.0))
  road_map = _map([lane])
  route = traffic.route_from_lanes(road_map.lanes, [1])
  line, start, until = 60.0, 20, 120
  out = traffic.simulate([_agent(route, 10.0, 8.0, 10.0,
                                 hold=(line, start, until))], road_map, 200)
  front = out.s[:, 0] + 4.5 / 2
  free = traffic.simulate([_agent(route, 10.0, 8.0, 10.0)], road_map, 200)
  # Before its first step the hold does not act at all ...
  np.testing.assert_array_equal(out.s[:start], free.s[:start])
  # ... then the agent stops behind the line and waits ...
  assert front[:until].max() < line
  assert out.v[until - 10:until, 0].max() < 0.05
  # ... and drives on once it is over.
  assert front[-1] > line + 20.0


def test_comfort_limits_how_fast_acceleration_rises_but_never_braking():
  lane = lane_graph.Lane(1, _straight(0.0, length=400.0))
  road_map = _map([lane])
  route = traffic.route_from_lanes(road_map.lanes, [1])
  jerk = 1.5
  comfort = traffic.simulate([_agent(route, 10.0, 0.0, 12.0, accel=2.0,
                                     max_jerk=jerk)], road_map, 100)
  plain = traffic.simulate([_agent(route, 10.0, 0.0, 12.0, accel=2.0)],
                           road_map, 100)
  accel = np.diff(comfort.v[:, 0]) / traffic.DT
  # From rest the acceleration ramps up from zero ...
  assert 0.0 < accel[0] <= jerk * traffic.DT + 1e-9
  assert (np.diff(accel) / traffic.DT).max() <= jerk + 1e-6
  # ... where IDM alone jumps to its full acceleration at once.
  assert np.diff(plain.v[:, 0])[0] / traffic.DT > 1.9
  # A car behind a stopped one still brakes at once.
  stopped = [_agent(route, 10.0, 12.0, 12.0, max_jerk=jerk),
             _agent(route, 60.0, 0.0, 0.0, frozen=True)]
  out = traffic.simulate(stopped, road_map, 150)
  assert (out.s[:, 1] - out.s[:, 0] - 4.5).min() > 0.5


def test_slowing_to_a_lower_desired_speed_is_comfortable():
  lane = lane_graph.Lane(1, _straight(0.0, length=400.0))
  road_map = _map([lane])
  route = traffic.route_from_lanes(road_map.lanes, [1])
  agent = _agent(route, 10.0, 12.0, 12.0, decel=1.5,
                 switch={'step': 10, 'v_desired': 4.0})
  out = traffic.simulate([agent], road_map, 120)
  accel = np.diff(out.v[:, 0]) / traffic.DT
  # IDM's free-road term alone would brake at ~80 x accel here.
  assert accel.min() >= -behaviours.FREE_ROAD_MIN_BRAKE - 1e-9
  assert abs(out.v[-1, 0] - 4.0) < 0.3


def test_every_agent_finds_its_own_route_point_whatever_the_lengths():
  """One binary search over all rows: rows padded to the longest route must
  stay sorted (an unsorted padding once sent some agents to wrong points)."""
  rng = np.random.default_rng(0)
  lengths = rng.uniform(10.0, 400.0, 60)
  lanes, agents_lanes = [], []
  for k, length in enumerate(lengths):
    # Two lanes in a row: the agent stands in the second.
    first = lane_graph.Lane(2 * k + 1, _straight(4.0 * k, length=20.0),
                            successors=[2 * k + 2])
    second = lane_graph.Lane(2 * k + 2, _straight(
        0.0, length=float(length), start=(20.0, 4.0 * k)))
    lanes += [first, second]
    agents_lanes.append([first.id, second.id])
  road_map = _map(lanes)
  agents = [_agent(traffic.route_from_lanes(road_map.lanes, ids), 0.0, 0.0,
                   10.0) for ids in agents_lanes]
  plan = traffic._plan(agents, road_map, list(range(len(agents))), 10)
  params = behaviours.Params.of(agents)
  s = 20.5 + rng.uniform(0.0, 1.0, len(agents)) * (lengths - 1.0)
  state = behaviours.step_state(plan, params, 0, s, np.zeros(len(s)),
                                np.zeros(0, bool))
  lane_index = {lid: k for k, lid in enumerate(sorted(road_map.lanes))}
  np.testing.assert_array_equal(state.lane_a,
                                [lane_index[ids[1]] for ids in agents_lanes])
  np.testing.assert_allclose(state.sa, s - 20.0, atol=0.05)


def _all_way_stop():
  road_map = maps.intersection_map(
      np.random.default_rng(0), arms=(0, 1, 2, 3), signalled=False,
      num_steps=200, left_lanes={k: False for k in range(4)},
      n_in={k: 1 for k in range(4)}, n_out={k: 1 for k in range(4)},
      parking={k: False for k in range(4)})
  return maps.finalize(road_map)


def _straight_through(road_map, arm, line_gap, speed, **kw):
  """A car going straight from `arm`, `line_gap` m before its stop line."""
  (src, conn), = [(s, c) for (k, t, s), c in
                  road_map.anchors.connectors.items()
                  if k == arm and t == 'straight']
  lanes = road_map.lanes
  route = traffic.route_from_lanes(lanes, [src, conn, lanes[conn].successors[0]])
  return _agent(route, lanes[src].length - line_gap, speed, 10.0, **kw), (
      lanes[src].length)


def test_all_way_stop_first_to_stop_goes_first_unless_courteous():
  """Two crossing cars at an all-way stop both stop at their lines; the one
  that stopped first crosses first, unless it waves the other through
  (`courtesy`) because that one stopped within its courtesy time."""
  road_map = _all_way_stop()
  order = {}
  for courtesy in (0.0, 3.0):
    first, line_a = _straight_through(road_map, 0, 15.0, 6.0,
                                      courtesy=courtesy)
    second, line_b = _straight_through(road_map, 1, 25.0, 6.0)
    out = traffic.simulate([first, second], road_map, 200)
    stop = [np.argmax((out.v[:, k] < behaviours.STOP_SPEED) &
                      (out.s[:, k] > line - 4.0 - behaviours.STOP_REACH))
            for k, line in ((0, line_a), (1, line_b))]
    # Each comes to rest at its line; the first one about 2 s earlier.
    assert 10 <= stop[1] - stop[0] <= 30, stop
    enter = [np.argmax(out.s[:, k] + 2.25 > line + 8.0)
             for k, line in ((0, line_a), (1, line_b))]
    assert min(enter) > max(stop)
    order[courtesy] = enter[0] < enter[1]
    xy0, _ = first.route.at(out.s[:, 0])
    xy1, _ = second.route.at(out.s[:, 1])
    assert np.linalg.norm(xy0 - xy1, axis=-1).min() > 4.0
  assert order == {0.0: True, 3.0: False}


def test_a_route_change_acts_from_its_step_only():
  """`simulate`'s route changes (how lane changes are placed) leave the
  rollout before their step as it is without them, across lanes split into
  segments and with traffic ahead on the lane left; after it the agent
  drives its new route."""
  from cplanner_jax.scenarios import assemble, families
  scene = families.build('lead_brake', np.random.default_rng(0), 'change')
  maps.finalize(scene.road_map)
  sdc = scene.agents[0]
  step = sdc.lane_change['step']
  plain = traffic.simulate(scene.agents, scene.road_map, families.NUM_STEPS)
  old_route = sdc.route
  changed = assemble.rollout_scene(scene)
  assert sdc.route is not old_route and sdc.lane_change is None
  np.testing.assert_array_equal(changed.s[:step + 1], plain.s[:step + 1])
  np.testing.assert_array_equal(changed.v[:step + 1], plain.v[:step + 1])
  # It ends in the lane it changed into.
  end = float(changed.s[-1, 0])
  lane = int(sdc.route.lane1[min(np.searchsorted(sdc.route.s, end),
                                 len(sdc.route.s) - 1)])
  assert lane not in old_route.lane_ranges()
