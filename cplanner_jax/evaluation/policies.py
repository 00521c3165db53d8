"""The evaluator's ego policies, by registry name (`methods.py`).

A reference method is a scripted policy on the simulator state; a learned
one is the planner of a training workdir, sampled as `config.policy` asks
and observing the tokens of the layout it was trained on.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import ml_collections

from cplanner_jax import methods
from cplanner_jax import planning
from cplanner_jax.planning import checkpoint
from cplanner_jax.sim import dynamics as dynamics_lib
from cplanner_jax.sim.agents import expert
from cplanner_jax.tokenize.config import TokenizerConfig


class CheckpointError(ValueError):
  """`config.policy.checkpoint` is missing or holds another planner kind."""


@dataclasses.dataclass
class LoadedPolicy:
  """An ego policy ready for the evaluator.

  Attributes:
    policy: `policy(params, observation, rng) -> Action`.
    params: its first argument (a planner's EMA weights; None for a
      reference policy).
    tokenizer: the layout a learned policy observes (its observations are
      built from it); None: the policy observes the simulator state.
  """

  policy: Callable
  params: Any = None
  tokenizer: TokenizerConfig | None = None


def reference_policy(name: str, dynamics: dynamics_lib.DynamicsModel
                     ) -> Callable:
  """A reference method's `policy(params, observation, rng) -> Action`
  (observation: the simulator state)."""
  name = methods.canonical_name(name)
  if name == 'expert':
    return expert.make_expert_policy(dynamics)
  if name == 'constant_velocity':
    return expert.make_constant_velocity_policy(dynamics)
  raise ValueError(f'config.policy.name={name!r}: expected a reference '
                   f'policy, one of {methods.REFERENCE_POLICIES}')


def load_learned_policy(policy_config: ml_collections.ConfigDict
                        ) -> LoadedPolicy:
  """`config.policy` of a learned planner: its checkpoint and sampler.

  Raises:
    FileNotFoundError, CheckpointError: a missing checkpoint or one of
      another kind, naming the path and `config.policy.checkpoint`.
  """
  method = methods.get(policy_config.name)
  name = policy_config.name
  path = policy_config.checkpoint
  if not path:
    raise CheckpointError(f'config.policy.name={name!r} needs '
                          'config.policy.checkpoint (a training workdir)')
  planner, params, train_config = checkpoint.load_planner(
      path, 'config.policy.checkpoint')
  if planner.kind != method.name:
    raise CheckpointError(
        f'config.policy.checkpoint={path!r} holds a {planner.kind!r} planner'
        f', but config.policy.name={name!r} needs a {method.name!r} one')
  steps = policy_config.steps
  if steps is None:
    steps = method.default_steps
  sampler = planning.PolicyConfig(
      steps=int(steps), num_candidates=int(policy_config.num_candidates),
      max_accel=float(policy_config.max_accel))
  generative_config = checkpoint.generative_config(train_config)
  return LoadedPolicy(
      policy=planning.make_policy(planner, generative_config, sampler),
      params=params,
      tokenizer=planner.tokenizer)


def load_policy(policy_config: ml_collections.ConfigDict,
                dynamics: dynamics_lib.DynamicsModel) -> LoadedPolicy:
  """`config.policy`'s ego policy, reference or learned.

  Raises:
    ValueError: `config.policy.name` names no method (naming the field).
    FileNotFoundError, CheckpointError: see `load_learned_policy`.
  """
  if methods.get(policy_config.name).learned:
    return load_learned_policy(policy_config)
  return LoadedPolicy(policy=reference_policy(policy_config.name, dynamics))
