"""The learned planners' ego policies (`planning/policy.py`): what each
kind samples, that the sampler's steps and candidate counts and the
observation change the result, and that only the generative kinds use the
key.

The parameters are perturbed: a fresh decoder outputs exactly 0
(`test_model_fresh_decoder.py`), so a fresh consistency policy would
return `c_skip(T) T z` whatever the scene.
"""

import dataclasses
import functools
import pathlib
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

_TESTS = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(_TESTS / 'sim'))
sys.path.insert(0, str(_TESTS / 'models'))
import models_helpers as lib  # noqa: E402  pylint: disable=g-import-not-at-top
import sim_helpers  # noqa: E402  pylint: disable=g-import-not-at-top
from cplanner_jax import generative  # noqa: E402
from cplanner_jax import planning  # noqa: E402
from cplanner_jax import tokenize  # noqa: E402
from cplanner_jax.models import Planner  # noqa: E402
from cplanner_jax.models import actions as actions_lib  # noqa: E402
from cplanner_jax.planning import candidates as candidates_lib  # noqa: E402
from cplanner_jax.planning import policy as policy_lib  # noqa: E402
from cplanner_jax.sim import env  # noqa: E402
from cplanner_jax.sim.config import SimConfig  # noqa: E402

GEN = generative.GenerativeConfig()
# The sampler's own step: the acceleration limit has its own tests below.
RAW = planning.PolicyConfig(max_accel=0.0)
SCHEDULE = GEN.consistency.schedule
KEY = jax.random.key(11)


def _observation(ahead: float, speed: float):
  """Tokens of a scene: the SDC at 10 m/s towards +x, a car `ahead` metres
  in front at `speed`, another beside it (the road edge at y = -5)."""
  scenario = sim_helpers.straight_line_scenario(
      [[-10.0, 0.0], [-10.0 + ahead, 0.0], [-20.0, 4.0]], [0.0, 0.0, 0.0],
      [10.0, speed, 8.0])
  state = env.reset(scenario, SimConfig(agents='log'))
  return tokenize.tokenize(state, tokenize.build_static(scenario))


@pytest.fixture(scope='module')
def observations():
  """A batch of 2 scenes `[2]`, and the same batch with its scenes
  swapped."""
  one, two = _observation(12.0, 0.0), _observation(30.0, 10.0)
  stack = lambda *obs: jax.tree.map(lambda *a: jnp.stack(a), *obs)
  return stack(one, two), stack(two, one)


@pytest.fixture(scope='module')
def planners():
  """{kind: (planner, perturbed params)} of the tiny planners."""
  out = {}
  for kind in ('consistency', 'diffusion', 'mlp', 'plant'):
    planner = lib.tiny(kind)[0]
    # Larger noise drives the diffusion and MLP plans to the action bounds,
    # where every scene gives the same clipped action.
    scale = 0.3 if kind == 'consistency' else 0.1
    out[kind] = planner, lib.perturb(lib.params(kind), 3, scale=scale)
  return out


@functools.lru_cache(maxsize=None)
def _jitted_policy(kind: str, config: planning.PolicyConfig):
  """One compiled policy per (kind, sampler settings)."""
  return lib.JIT(planning.make_policy(lib.tiny(kind)[0], GEN, config))


def _act(planner, params, observation, key, config=RAW):
  return _jitted_policy(planner.kind, config)(params, observation, key)


def _first_step(planner, normalized):
  """The executed step of K = 1 normalised plans `[B, 1, H * 3]`."""
  plans = actions_lib.denormalize(actions_lib.unflatten(normalized),
                                  planner.action_space)
  return plans[:, 0, 0, :]


def test_one_step_consistency_is_f_at_T_of_the_keys_noise(planners,
                                                          observations):
  """The paper's one-step policy: the first step of f(T z, T), z the key's
  standard normal draw `[B, 1, H * 3]`, f = c_skip x + c_out F."""
  planner, params = planners['consistency']
  observation = observations[0]
  action = _act(planner, params, observation, KEY)
  z = jax.random.normal(KEY, (2, 1, planner.action_space.dim))
  t = jnp.full((2, 1), SCHEDULE.t_max)

  @lib.JIT
  def f_at_T(params, observation, z):
    encoding = planner.apply({'params': params}, observation,
                             method=Planner.encode)
    net = lambda x, t: planner.apply({'params': params}, encoding, x, t,
                                     method=Planner.decode_network)
    return generative.consistency_function(net, SCHEDULE.t_max * z, t,
                                           SCHEDULE)

  expected = f_at_T(params, observation, z)
  np.testing.assert_allclose(action.data, _first_step(planner, expected),
                             rtol=1e-5, atol=1e-5)
  assert action.data.shape == (2, 3) and action.valid.shape == (2, 1)
  # The network's part is not negligible: c_skip(T) T z alone is far off.
  skip_only = generative.consistency_function(
      lambda x, t: jnp.zeros_like(x), SCHEDULE.t_max * z, t, SCHEDULE)
  assert float(jnp.max(jnp.abs(
      action.data - _first_step(planner, skip_only)))) > 1e-2


def test_multistep_consistency_renoises_at_the_chosen_times(planners,
                                                            observations):
  planner, params = planners['consistency']
  observation = observations[0]
  two = _act(planner, params, observation, KEY,
             planning.PolicyConfig(max_accel=0.0, steps=2))
  taus = planning.multistep_taus(SCHEDULE, 2)
  assert taus.shape == (1,) and SCHEDULE.eps < float(taus[0]) < (
      SCHEDULE.t_max)
  shape = (2, 1, planner.action_space.dim)

  @lib.JIT
  def two_steps(params, observation):
    fn = policy_lib.consistency_fn(
        planner, params,
        planner.apply({'params': params}, observation, method=Planner.encode),
        SCHEDULE)
    k0, k_steps = jax.random.split(KEY)
    x = fn(SCHEDULE.t_max * jax.random.normal(k0, shape),
           jnp.full(shape[:-1], SCHEDULE.t_max))
    z = jax.random.normal(jax.random.split(k_steps, 1)[0], shape)
    return fn(x + jnp.sqrt(taus[0] ** 2 - SCHEDULE.eps ** 2) * z,
              jnp.full(shape[:-1], taus[0]))

  x = two_steps(params, observation)
  np.testing.assert_allclose(two.data, _first_step(planner, x), rtol=1e-5,
                             atol=1e-5)
  one = _act(planner, params, observation, KEY)
  three = _act(planner, params, observation, KEY,
               planning.PolicyConfig(max_accel=0.0, steps=3))
  explicit = _act(planner, params, observation, KEY,
                  planning.PolicyConfig(max_accel=0.0, steps=2, taus=(0.5,)))
  for other in (one, three, explicit):
    assert float(jnp.max(jnp.abs(other.data - two.data))) > 1e-3
  descending = planning.multistep_taus(SCHEDULE, 4)
  assert descending.shape == (3,) and bool(jnp.all(jnp.diff(descending) < 0))


def test_diffusion_runs_dpm_solver_for_the_configured_steps(planners,
                                                            observations):
  planner, params = planners['diffusion']
  observation = observations[0]
  shape = (2, 1, planner.action_space.dim)
  actions = {}
  for steps in (2, 5):
    actions[steps] = _act(planner, params, observation, KEY,
                          planning.PolicyConfig(max_accel=0.0, steps=steps))
    solver = dataclasses.replace(GEN.dpm_solver, num_steps=steps)

    @lib.JIT
    def dpm(params, observation, solver=solver):
      encoding = planner.apply({'params': params}, observation,
                               method=Planner.encode)
      denoiser = policy_lib.denoiser_fn(planner, params, encoding, GEN.edm)
      return generative.sample_dpm_solver(denoiser, KEY, shape, solver)

    expected = dpm(params, observation)
    np.testing.assert_allclose(actions[steps].data,
                               _first_step(planner, expected), rtol=1e-4,
                               atol=1e-4)
  assert float(jnp.max(jnp.abs(actions[2].data - actions[5].data))) > 1e-3


@pytest.mark.parametrize('kind', ['consistency', 'diffusion'])
def test_candidates_are_drawn_and_the_cheapest_executed(kind, planners,
                                                        observations):
  planner, params = planners[kind]
  observation = observations[0]
  config = planning.PolicyConfig(max_accel=0.0, steps=2, num_candidates=4)
  action = _act(planner, params, observation, KEY, config)
  normalized = lib.JIT(lambda p, o, k: planning.sample_plans(
      planner, p, o, k, GEN, config))(params, observation, KEY)
  assert normalized.shape == (2, 4, planner.action_space.dim)
  plans = actions_lib.denormalize(actions_lib.unflatten(normalized),
                                  planner.action_space)
  # K different plans per scene, not one repeated.
  spread = jnp.abs(plans[:, 1:] - plans[:, :1]).max(axis=(-1, -2))
  assert float(spread.min()) > 1e-3
  costs = lib.JIT(jax.vmap(lambda o, p: candidates_lib.candidate_costs(
      o, p, planner.tokenizer, config.candidate_cost)['total']))(
          observation, plans)
  best = np.asarray(jnp.argmin(costs, -1))
  np.testing.assert_allclose(action.data, plans[np.arange(2), best, 0],
                             rtol=1e-5, atol=1e-5)
  assert action.info['candidates'].shape == (2, 4, lib.HORIZON, 2)
  np.testing.assert_allclose(
      action.info['plan'], action.info['candidates'][np.arange(2), best],
      rtol=1e-5, atol=1e-5)
  # One candidate is another sample.
  single = _act(planner, params, observation, KEY,
                planning.PolicyConfig(max_accel=0.0, steps=2))
  assert float(jnp.max(jnp.abs(single.data - action.data))) > 1e-3


@pytest.mark.parametrize('kind', ['consistency', 'diffusion', 'mlp',
                                  'plant'])
def test_the_observation_decides_and_only_generative_kinds_use_the_key(
    kind, planners, observations):
  planner, params = planners[kind]
  observation, swapped = observations
  config = planning.PolicyConfig(max_accel=0.0, steps=2)
  action = _act(planner, params, observation, KEY, config).data
  # Each scene is planned from its own tokens: swapping the scenes of the
  # batch swaps the regression kinds' actions; a different scene under the
  # same noise gives a different action.
  on_swapped = _act(planner, params, swapped, KEY, config).data
  assert float(jnp.max(jnp.abs(on_swapped[0] - action[0]))) > 1e-3
  other_key = _act(planner, params, observation, jax.random.key(12),
                   config).data
  if kind in ('mlp', 'plant'):
    np.testing.assert_array_equal(other_key, action)
    np.testing.assert_allclose(on_swapped, action[::-1], rtol=1e-5,
                               atol=1e-6)
  else:
    assert float(jnp.max(jnp.abs(other_key - action))) > 1e-3


def test_regression_kinds_execute_the_regressed_plan(planners, observations):
  for kind in ('mlp', 'plant'):
    planner, params = planners[kind]
    observation = observations[0]
    # Sampler settings are ignored: the compiled steps=2 policy serves.
    action = _act(planner, params, observation, KEY,
                  planning.PolicyConfig(max_accel=0.0, steps=2))
    plan = lib.JIT(lambda p, o: planner.apply(
        {'params': p}, planner.apply({'params': p}, o, method=Planner.encode),
        method=Planner.regress))(params, observation)
    np.testing.assert_allclose(action.data,
                               _first_step(planner, plan[:, None]),
                               rtol=1e-5, atol=1e-6)


def test_bad_sampler_settings_are_refused():
  with pytest.raises(ValueError, match='policy.steps=0'):
    planning.PolicyConfig(max_accel=0.0, steps=0)
  with pytest.raises(ValueError, match='policy.num_candidates=0'):
    planning.PolicyConfig(num_candidates=0)
  with pytest.raises(ValueError, match='policy.max_accel=-1.0'):
    planning.PolicyConfig(max_accel=-1.0)


def test_the_acceleration_limit_caps_speeding_up_and_nothing_else():
  """dx at most speed x dt + max_accel dt^2; braking, reversing, dy and
  dyaw as planned."""
  steps = jnp.asarray([[0.9, 0.1, 0.01],    # from rest: capped at 0.02
                       [0.015, -0.1, 0.0],  # from rest, gently: kept
                       [1.5, 0.2, -0.02],   # at 10 m/s: capped at 1.02
                       [0.3, 0.0, 0.05],    # at 10 m/s, braking: kept
                       [-0.1, 0.0, 0.0]])   # at rest, reversing: kept
  speed = jnp.asarray([0.0, 0.0, 10.0, 10.0, 0.0])
  limited = policy_lib.limit_acceleration(steps, speed, 2.0)
  np.testing.assert_allclose(limited[:, 0],
                             [0.02, 0.015, 1.02, 0.3, -0.1], rtol=1e-6)
  np.testing.assert_array_equal(limited[:, 1:], steps[:, 1:])


def test_the_executed_step_keeps_within_the_acceleration_limit(planners):
  """`choose_action` with `max_accel` (as `make_policy` calls it): from rest
  (the SDC and the car ahead stopped), a plan that steps off at 9 m/s
  executes max_accel dt^2, the rest of its step as planned; without the
  limit it executes the plan's step."""
  planner, _ = planners['consistency']
  scenario = sim_helpers.straight_line_scenario(
      [[-10.0, 0.0], [10.0, 0.0], [-20.0, 4.0]], [0.0, 0.0, 0.0],
      [0.0, 0.0, 8.0])
  state = env.reset(scenario, SimConfig(agents='log'))
  observation = jax.tree.map(
      lambda a: a[None],
      tokenize.tokenize(state, tokenize.build_static(scenario)))
  assert float(tokenize.ego_speed(observation)[0]) == 0.0
  raw = jnp.tile(jnp.asarray([0.9, 0.1, 0.01]), (1, 1, lib.HORIZON, 1))
  normalized = actions_lib.flatten(
      actions_lib.normalize(raw, planner.action_space))
  choose = lambda config: lib.JIT(lambda o, n: planning.choose_action(
      planner, o, n, config))(observation, normalized)
  free = choose(RAW)
  limited = choose(planning.PolicyConfig(max_accel=1.0))
  np.testing.assert_allclose(free.data[0], raw[0, 0, 0], rtol=1e-5)
  np.testing.assert_allclose(limited.data[0, 0], 1.0 * 0.1 * 0.1, rtol=1e-5)
  np.testing.assert_allclose(limited.data[0, 1:], free.data[0, 1:],
                             rtol=1e-6)


def test_one_candidate_executes_the_first_step_of_its_plan(planners,
                                                          observations):
  """K = 1 is the paper's policy: no scoring, the sampled plan's first
  step; K copies of that plan choose it again."""
  planner, _ = planners['consistency']
  observation = observations[0]
  normalized = jax.random.normal(jax.random.key(3),
                                 (2, 1, planner.action_space.dim))
  choose = lib.JIT(lambda o, n: planning.choose_action(planner, o, n, RAW))
  single = choose(observation, normalized)
  np.testing.assert_allclose(single.data, _first_step(planner, normalized),
                             rtol=1e-6, atol=1e-6)
  assert single.valid.shape == (2, 1) and bool(jnp.all(single.valid))
  assert single.info['candidates'].shape == (2, 1, lib.HORIZON, 2)
  np.testing.assert_array_equal(single.info['plan'],
                                single.info['candidates'][:, 0])
  copies = choose(observation, jnp.repeat(normalized, 3, axis=1))
  np.testing.assert_allclose(copies.data, single.data, rtol=1e-6, atol=1e-6)
  np.testing.assert_allclose(copies.info['plan'], single.info['plan'],
                             rtol=1e-6, atol=1e-6)
