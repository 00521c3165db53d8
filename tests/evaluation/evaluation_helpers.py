"""A stochastic ego policy for the evaluator's randomness tests.

Imported by name (`import evaluation_helpers`): pytest puts this folder on
`sys.path`; the subprocess scripts of `test_evaluate.py` put it there
themselves."""

import jax

from cplanner_jax.sim import agents, dynamics


def noisy_constant_velocity(params, state, rng):
  """Constant velocity plus noise from the step's key: a policy whose result
  depends on every random number it is given."""
  action = agents.make_constant_velocity_policy(dynamics.DeltaLocal())(
      params, state, rng)
  noise = 0.3 * jax.random.normal(rng, action.data.shape)
  return action.replace(data=action.data + noise)
