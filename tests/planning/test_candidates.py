"""K-candidate scoring from the observation: poses along a plan, collision
with constant-velocity neighbours, off-road against road tokens, progress
along S_route, and the choice of the cheapest plan."""

import sys
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / 'sim'))
import sim_helpers  # noqa: E402  pylint: disable=g-import-not-at-top
from cplanner_jax import tokenize  # noqa: E402
from cplanner_jax.planning import candidates  # noqa: E402
from cplanner_jax.sim import env  # noqa: E402
from cplanner_jax.sim.config import SimConfig  # noqa: E402


def test_plan_poses_compose_delta_local_steps():
  plans = jnp.array([[[1.0, 0.0, np.pi / 2], [1.0, 0.0, 0.0],
                      [0.0, 2.0, -np.pi / 2]]])
  xy, yaw = candidates.plan_poses(plans)
  np.testing.assert_allclose(xy[0], [[1, 0], [1, 1], [-1, 1]], atol=1e-6)
  np.testing.assert_allclose(yaw[0], [np.pi / 2, np.pi / 2, 0.0], atol=1e-6)


@pytest.fixture(scope='module')
def observation():
  # The SDC reaches the origin at frame 10 heading +x at 10 m/s; a stopped
  # car (4.5 m long)
  # 8 m ahead, so its rear is at 5.75 m; the road edge runs along y = -5
  # towards +x (the road to its left).
  scenario = sim_helpers.straight_line_scenario(
      [[-10.0, 0.0], [8.0, 0.0]], [0.0, 0.0], [10.0, 0.0])
  state = env.reset(scenario, SimConfig(agents='log'))
  static = tokenize.build_static(scenario)
  return jax.jit(tokenize.tokenize)(state, static)


def _plans(horizon=10):
  ahead = np.tile([1.0, 0.0, 0.0], (horizon, 1))  # 10 m: into the car
  stop = np.zeros((horizon, 3))
  slow = np.tile([0.3, 0.0, 0.0], (horizon, 1))  # 3 m: front at 5.25 m
  right = np.tile([0.3, -0.6, 0.0], (horizon, 1))  # to y = -6: off-road
  return jnp.asarray(np.stack([ahead, stop, slow, right]), jnp.float32)


def test_costs_hand_cases(observation):
  costs = jax.jit(candidates.candidate_costs)(observation, _plans())
  np.testing.assert_array_equal(costs['collision'], [1, 0, 0, 0])
  np.testing.assert_array_equal(costs['offroad'], [0, 0, 0, 1])
  np.testing.assert_allclose(costs['progress'], [10.0, 0.0, 3.0, 3.0],
                             atol=1e-4)
  weights = candidates.CandidateCost()
  full = weights.progress_speed * 10 * 0.1
  np.testing.assert_allclose(costs['total'], [
      weights.collision - 10 / full, 0.0, -3 / full,
      weights.offroad - 3 / full], rtol=1e-5, atol=1e-6)


def test_select_plan_takes_the_cheapest_per_observation(observation):
  plans = _plans()
  batched = jax.tree.map(lambda a: jnp.stack([a, a]), observation)
  chosen = jax.jit(candidates.select_plan)(
      batched, jnp.stack([plans, plans[::-1]]))
  np.testing.assert_allclose(chosen, jnp.stack([plans[2], plans[2]]))


def test_other_layouts_are_refused(observation):
  with pytest.raises(ValueError, match='default token layout'):
    candidates.candidate_costs(
        observation, _plans(),
        tokenize.TokenizerConfig.for_layout('latentdriver'))


def test_the_weights_decide_which_plan_is_the_cheapest(observation):
  plans = _plans()
  select = jax.jit(candidates.select_plan, static_argnames='cost')
  # Default weights: the slow plan (no collision, on the road, progress).
  np.testing.assert_array_equal(select(observation, plans), plans[2])
  # Collisions free: the most progress wins, into the stopped car.
  np.testing.assert_array_equal(
      select(observation, plans, cost=candidates.CandidateCost(collision=0.0)),
      plans[0])
  # Off-road free: the right turn ties with the slow plan's progress; the
  # tie goes to the lower index.
  free = candidates.CandidateCost(offroad=0.0)
  np.testing.assert_array_equal(select(observation, plans, cost=free),
                                plans[2])
  np.testing.assert_array_equal(select(observation, plans[::-1], cost=free),
                                plans[3])  # now first: the right turn
  # Nothing weighed: every plan costs 0 and the first is kept.
  nothing = candidates.CandidateCost(collision=0.0, offroad=0.0, progress=0.0)
  np.testing.assert_array_equal(
      select(observation, plans[::-1], cost=nothing), plans[::-1][0])


def test_one_candidate_is_kept_as_it_is(observation):
  plan = _plans()[1:2]  # [1, H, 3]
  np.testing.assert_array_equal(
      jax.jit(candidates.select_plan)(observation, plan), plan[0])


def test_plans_without_a_candidate_axis_are_refused(observation):
  with pytest.raises(AssertionError, match='rank'):
    candidates.candidate_costs(observation, _plans()[0])
