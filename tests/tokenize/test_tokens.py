"""Per-step tokens, hand-computed (raw units unless said otherwise)."""

import dataclasses

import jax
import numpy as np
import pytest

from cplanner_jax.data.datatypes import MapType
from cplanner_jax.data.datatypes import ObjectType
from cplanner_jax.sim import env
from cplanner_jax.sim.config import SimConfig
from cplanner_jax.sim.dynamics.base import Action
from cplanner_jax.tokenize import LatentDriverType
from cplanner_jax.tokenize import TokenType
from cplanner_jax.tokenize import build_static
from cplanner_jax.tokenize import build_static_batch
from cplanner_jax.tokenize import ego_speed
from cplanner_jax.tokenize import make_observation_fn
from cplanner_jax.tokenize import raw_tokens
from cplanner_jax.tokenize import slots
from cplanner_jax.tokenize import tokenize
from tokenize_helpers import LATENTDRIVER
from tokenize_helpers import RAW
from tokenize_helpers import jit_tokenize
from tokenize_helpers import line
from tokenize_helpers import make_scenario
from tokenize_helpers import observe

EDGE = MapType.ROAD_EDGE_BOUNDARY
SLOTS = slots(RAW)
HALF_PI = np.pi / 2


def _group(obs, name, config=RAW):
  part = slots(config)[name]
  return obs.tokens[part], obs.types[part], obs.mask[part]


def _assert_masked_rows_zero(obs):
  assert np.all(obs.tokens[~obs.mask] == 0)
  assert np.all(obs.types[~obs.mask] == 0)
  assert np.all(obs.route[~obs.route_mask] == 0)


def _rotated_scene():
  """Ego at (10, 21) heading +y; a road edge along +y at x = 14 (the ego's
  right); a car 15 m ahead and 3 m left, turned 0.3 rad further left."""
  ego = dict(x=10.0, y=21.0, yaw=HALF_PI, vel_y=5.0, is_sdc=True,
             length=5.0, width=2.0)
  car = dict(x=7.0, y=36.0, yaw=HALF_PI + 0.3, vel_x=-4.0, vel_y=3.0,
             length=4.0, width=1.8)
  return make_scenario([ego, car], [(line([14, 0], [14, 60], 61), EDGE, 1)])


def test_rotated_ego():
  obs, _, _ = observe(_rotated_scene())
  _assert_masked_rows_zero(obs)
  tokens, types, mask = _group(obs, 'neighbours')
  assert mask.sum() == 1 and types[0] == TokenType.VEHICLE
  np.testing.assert_allclose(tokens[0], [15, 3, 1.8, 4.0, 0.3, 5.0],
                             atol=1e-4)
  # The 60 m edge -> 6 pieces centred at y = 5, 15, ..., 55, i.e. local
  # x = y - 21; nearest first by centre distance sqrt(x^2 + 4^2).
  tokens, types, mask = _group(obs, 'road')
  assert mask.sum() == 6 and np.all(types[:6] == TokenType.ROAD)
  np.testing.assert_allclose(tokens[:6, 0], [4, -6, 14, -16, 24, 34],
                             atol=1e-4)
  np.testing.assert_allclose(tokens[:6, 1], -4, atol=1e-4)
  np.testing.assert_allclose(tokens[:6, 2:5], [[0.5, 10, 0]] * 6, atol=1e-5)
  np.testing.assert_allclose(tokens[:6, 5], [2, 1, 3, 0, 4, 5])
  ego_tokens, ego_types, _ = _group(obs, 'ego')
  np.testing.assert_allclose(ego_tokens[0], [0, 0, 2.0, 5.0, 0, 5.0])
  assert ego_types[0] == TokenType.EGO


def test_normalisation():
  config = dataclasses.replace(RAW, normalize=True)
  raw, _, _ = observe(_rotated_scene())
  normed, _, _ = observe(_rotated_scene(), config)
  scale = np.array([40, 10, 10, 10, np.pi, 100])
  road = SLOTS['road']
  np.testing.assert_allclose(normed.tokens[road], raw.tokens[road] / scale,
                             atol=1e-6)
  scale[-1] = 30
  for name in ('neighbours', 'ego'):
    np.testing.assert_allclose(normed.tokens[SLOTS[name]],
                               raw.tokens[SLOTS[name]] / scale, atol=1e-6)
  np.testing.assert_allclose(normed.route, raw.route / [40, 40, np.pi],
                             atol=1e-6)
  tokens, route = raw_tokens(normed, config)
  np.testing.assert_allclose(tokens, raw.tokens, atol=1e-4)
  np.testing.assert_allclose(route, raw.route, atol=1e-4)


@pytest.mark.parametrize('layout', ['raw', 'normalised', 'latentdriver'])
def test_ego_speed_reads_the_egos_own_token(layout):
  """5 m/s in every layout, not the neighbour's 5 m/s (the scene's car
  moves at 5 m/s too, so give the ego 7)."""
  config = {'raw': RAW, 'normalised': dataclasses.replace(RAW, normalize=True),
            'latentdriver': LATENTDRIVER}[layout]
  ego = dict(x=10.0, y=21.0, yaw=HALF_PI, vel_x=0.0, vel_y=7.0, is_sdc=True,
             length=5.0, width=2.0)
  car = dict(x=7.0, y=36.0, yaw=HALF_PI, vel_y=5.0, length=4.0, width=1.8)
  scene = make_scenario([car, ego], [(line([14, 0], [14, 60], 61), EDGE, 1)])
  obs, _, _ = observe(scene, config)
  np.testing.assert_allclose(ego_speed(obs, config), 7.0, atol=1e-5)


def test_objects_on_the_fov_border():
  # Ego at the origin heading +x, so local = global exactly. Borders belong
  # to the FOV: |x| <= 40 and |y| <= 10.
  cases = [((40, 0), True), ((40.01, 0), False), ((0, 10), True),
           ((0, -10.01), False), ((-40, -10), True), ((-40.01, 0), False),
           ((12, -10), True)]
  objects = [dict(x=0.0, y=0.0, yaw=0.0, is_sdc=True)]
  objects += [dict(x=x, y=y, yaw=0.0) for (x, y), _ in cases]
  # Road rectangles centred exactly on the x border (in) and just beyond.
  scenario = make_scenario(objects, [
      (line([35, 5], [45, 5]), EDGE, 1),
      (line([35.02, -5], [45.02, -5]), EDGE, 2)])
  obs, _, _ = observe(scenario)
  tokens, _, mask = _group(obs, 'neighbours')
  got = sorted(tuple(np.round(t[:2], 3)) for t in tokens[mask])
  assert got == sorted((float(x), float(y)) for (x, y), keep in cases
                       if keep)
  tokens, _, mask = _group(obs, 'road')
  np.testing.assert_allclose(tokens[mask][:, :2], [[40, 5]])


def test_more_than_40_road_segments_keeps_the_nearest():
  rng = np.random.default_rng(3)
  centres = np.stack([rng.uniform(-39, 39, 70), rng.uniform(-9, 9, 70)], -1)
  centres[:5] = [[0, 12], [0, -11], [41, 0], [-45, 3], [2, 30]]  # outside
  polylines = [(line(c - [0.5, 0], c + [0.5, 0]), EDGE, i)
               for i, c in enumerate(centres)]
  scenario = make_scenario([dict(x=0.0, y=0.0, yaw=0.0, is_sdc=True)],
                           polylines)
  obs, _, _ = observe(scenario)
  tokens, _, mask = _group(obs, 'road')
  assert mask.all()
  inside = centres[5:]
  order = np.argsort(np.hypot(*inside.T), kind='stable')[:40]
  np.testing.assert_allclose(tokens[:, :2], inside[order], atol=1e-5)


def test_invalid_objects_masked_and_classes_typed():
  t = np.arange(91)
  objects = [
      dict(x=0.0, y=0.0, yaw=0.0, is_sdc=True),
      dict(x=5.0, y=1.0, yaw=0.0, valid=t != 10),   # invalid now only
      dict(x=6.0, y=1.0, yaw=0.0, valid=t == 10,    # valid now only
           type=ObjectType.PEDESTRIAN, length=0.8, width=0.8),
      dict(x=7.0, y=-1.0, yaw=0.0, type=ObjectType.CYCLIST),
      dict(x=8.0, y=-1.0, yaw=0.0, type=ObjectType.OTHER),
      dict(x=9.0, y=2.0, yaw=0.0, valid=False),
  ]
  obs, _, _ = observe(make_scenario(objects))
  _assert_masked_rows_zero(obs)
  tokens, types, mask = _group(obs, 'neighbours')
  assert mask.sum() == 3
  np.testing.assert_allclose(tokens[:3, 0], [6, 7, 8])
  np.testing.assert_array_equal(types[:3], [TokenType.PEDESTRIAN,
                                            TokenType.CYCLIST,
                                            TokenType.OTHER])
  np.testing.assert_allclose(tokens[0, 2:4], [0.8, 0.8])


def test_more_neighbours_than_slots_keeps_the_nearest():
  config = dataclasses.replace(RAW, num_neighbours=3)
  objects = [dict(x=0.0, y=0.0, yaw=0.0, is_sdc=True)]
  objects += [dict(x=x, y=0.5, yaw=0.0) for x in (-9, 3, 30, -2, 6)]
  obs, _, _ = observe(make_scenario(objects), config)
  tokens, _, mask = _group(obs, 'neighbours', config)
  assert mask.all()
  np.testing.assert_allclose(tokens[:, 0], [-2, 3, 6])
  assert obs.tokens.shape == (40 + 20 + 3 + 1, 6)


def test_latentdriver_layout_by_hand():
  ego = dict(x=10.0, y=21.0, yaw=HALF_PI, vel_y=5.0, is_sdc=True,
             length=5.0, width=2.0)
  objects = [
      dict(x=7.0, y=36.0, yaw=HALF_PI + 0.3, vel_x=-4.0, vel_y=3.0,
           length=4.0, width=1.8),
      ego,                                   # the SDC is slot 1
      dict(x=10.0, y=80.0, yaw=0.0),         # 59 m ahead: outside
      dict(x=11.0, y=22.0, yaw=0.0, valid=False)]
  # 50 short edges ahead (ids 0..49) and one more id (50) that the harness
  # skips; all within the FOV.
  polylines = [(line([13.5, 1 + i], [13.5, 1.6 + i], 3), EDGE, i)
               for i in range(51)]
  log_x = np.full(91, 10.0)
  log_y = 21.0 + (np.arange(91) - 10) * 0.5
  objects[1] = dict(ego, x=log_x, y=log_y)
  obs, _, _ = observe(make_scenario(objects, polylines, num_points=256),
                      LATENTDRIVER)
  part = slots(LATENTDRIVER)
  assert obs.tokens.shape == (188, 7)
  assert (part['route'].stop, part['objects'].stop) == (20, 148)
  np.testing.assert_array_equal(obs.types, obs.tokens[:, 0])
  objects_rows = obs.tokens[part['objects']]
  np.testing.assert_allclose(
      objects_rows[0], [2, 15, 3, 1.8, 4.0, np.degrees(0.3), 5.0], atol=1e-3)
  np.testing.assert_allclose(objects_rows[1], [4, 0, 0, 2.0, 5.0, 0, 5.0],
                             atol=1e-5)
  assert np.all(objects_rows[2:] == 0)
  # Road: 50 in view, the harness keeps the *last* 40 in storage order
  # (ids 10..49: local x = 1.3 + i - 21), not the nearest 40.
  road_rows = obs.tokens[part['road']]
  assert np.all(road_rows[:, 0] == LatentDriverType.ROAD)
  np.testing.assert_allclose(road_rows[:, 1], np.arange(10, 50) + 1.3 - 21,
                             atol=1e-4)
  np.testing.assert_allclose(road_rows[:, 5], 0, atol=1e-3)  # degrees
  # Route: the first 20 stored rectangles, not FOV-cropped; the log runs
  # from y = 16 to 61 (45 m) -> 5 pieces of 9 m, heading +y (0 deg local).
  route_rows = obs.tokens[part['route']]
  assert np.all(route_rows[:5, 0] == LatentDriverType.ROUTE)
  assert np.all(route_rows[5:] == 0)
  np.testing.assert_allclose(route_rows[:5, 1], -5 + 4.5 + 9 * np.arange(5),
                             atol=1e-4)
  np.testing.assert_allclose(route_rows[:5, 3:7],
                             [[2.0, 9.0, 0, i] for i in range(5)], atol=1e-4)


def test_latentdriver_road_fill_with_few_in_view():
  # 3 of 6 stored rectangles in view (storage rows 0, 2, 4): the harness
  # keeps them plus the first 37 empty rows, all in storage order, so they
  # stay at positions 0, 2, 4 with zero rows between.
  polylines = [(line([x, 5], [x + 1, 5], 3), EDGE, i)
               for i, x in enumerate([0, 100, 10, 200, 20, 300, 0])]
  scenario = make_scenario([dict(x=0.0, y=0.0, yaw=0.0, is_sdc=True)],
                           polylines)
  obs, _, _ = observe(scenario, LATENTDRIVER)
  road_rows = obs.tokens[slots(LATENTDRIVER)['road']]
  nonzero = np.flatnonzero(road_rows[:, 0])
  np.testing.assert_array_equal(nonzero, [0, 2, 4])
  np.testing.assert_allclose(road_rows[nonzero, 1], [0.5, 10.5, 20.5])


def test_batched_equals_per_scenario_and_vmap():
  scenes = [_rotated_scene(),
            make_scenario([dict(x=1.0, y=2.0, yaw=-2.0, is_sdc=True),
                           dict(x=3.0, y=-1.0, yaw=1.0)],
                          [(line([-20, -20], [20, 20], 5), EDGE, 4)])]
  statics = build_static_batch(scenes, RAW)
  states = jax.vmap(env.reset)(jax.tree.map(
      lambda *a: np.stack(a), *scenes))
  batched = jit_tokenize(states, statics, config=RAW)
  mapped = jax.jit(jax.vmap(lambda s, st: tokenize(s, st, RAW)))(states,
                                                                 statics)
  for i, scene in enumerate(scenes):
    single, _, _ = observe(scene)
    for a, b, c in zip(jax.tree.leaves(single), jax.tree.leaves(batched),
                       jax.tree.leaves(mapped)):
      np.testing.assert_allclose(np.asarray(b)[i], a, atol=1e-5)
      np.testing.assert_allclose(np.asarray(c)[i], a, atol=1e-5)


def test_observation_fn_inside_rollout():
  """The policy sees the tokens of the state before each step."""
  scenario = _rotated_scene()
  static = build_static(scenario, RAW)
  config = SimConfig(agents='log', num_steps=3)
  state = env.reset(scenario, config)
  observation_fn = make_observation_fn(static, RAW)

  def policy(params, observation, rng):
    del params, rng
    assert observation.tokens.shape == (188, 6)
    return Action.create(np.array([1.0, 0.0, 0.0], np.float32))  # 1 m ahead

  out = jax.jit(lambda s: env.rollout(
      s, policy=policy, params=None, rng=jax.random.PRNGKey(0),
      config=config, observation_fn=observation_fn,
      metrics_fn=observation_fn))(state)
  seen = jax.tree.map(np.asarray, out.metrics)
  assert seen.tokens.shape == (4, 188, 6)
  # The ego advances 1 m/step along +y; the car replays its (static) log.
  car_x = seen.tokens[:, SLOTS['neighbours'].start, 0]
  np.testing.assert_allclose(car_x, [15, 14, 13, 12], atol=1e-4)
  _assert_masked_rows_zero(seen)


def test_static_of_another_layout_is_refused():
  scenario = _rotated_scene()
  static = build_static(scenario, RAW)
  with pytest.raises(ValueError, match='built for another layout'):
    tokenize(env.reset(scenario), static, LATENTDRIVER)
