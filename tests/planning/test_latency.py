"""`planning/latency.py`: the timing loop calls what it times a known
number of times, and the fused planning step is the policy on the
tokenized states, one program whatever the parameters."""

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
from cplanner_jax.planning import latency  # noqa: E402
from cplanner_jax.sim import env  # noqa: E402
from cplanner_jax.sim.config import SimConfig  # noqa: E402


def test_median_ms_times_every_run_after_two_warm_up_calls():
  calls = []

  def fn(x):
    calls.append(x)
    return jnp.asarray(x)

  ms = latency.median_ms(fn, (1.0,), runs=5)
  assert len(calls) == 5 + 2
  assert isinstance(ms, float) and np.isfinite(ms) and ms >= 0


def _states_and_statics():
  """States and statics `[2]` of two straight-line scenes."""
  scenes = [sim_helpers.straight_line_scenario(
      [[-10.0, 0.0], [-10.0 + ahead, 0.0]], [0.0, 0.0], [10.0, 5.0])
            for ahead in (12.0, 30.0)]
  states = [env.reset(s, SimConfig(agents='log')) for s in scenes]
  statics = [tokenize.build_static(s) for s in scenes]
  stack = lambda trees: jax.tree.map(lambda *a: jnp.stack(a), *trees)
  return stack(states), stack(statics)


# About 30 s alone: the tiny planner's initialisation and two compiles.
@pytest.mark.slow
def test_the_step_is_the_policy_on_the_tokens_in_one_program():
  planner = lib.tiny('consistency')[0]
  gen = generative.GenerativeConfig()
  # The plan's own step: the acceleration limit would cap both actions.
  config = planning.PolicyConfig(steps=1, max_accel=0.0)
  step = latency.make_step_fn(planner, config, gen, planner.tokenizer)
  states, statics = _states_and_statics()
  key = jax.random.key(5)
  params = lib.perturb(lib.params('consistency'), 3, scale=0.3)
  data = step(params, states, statics, key)
  assert data.shape == (2, 3)
  observation = tokenize.tokenize(states, statics, planner.tokenizer)
  expected = lib.JIT(planning.make_policy(planner, gen, config))(
      params, observation, key).data
  np.testing.assert_allclose(data, expected, rtol=1e-5, atol=1e-5)
  # Other parameters (another checkpoint) change the action, not the
  # program.
  other = step(lib.perturb(lib.params('consistency'), 4, scale=0.3), states,
               statics, key)
  assert float(jnp.max(jnp.abs(other - data))) > 1e-3
  assert step._cache_size() == 1  # pylint: disable=protected-access
