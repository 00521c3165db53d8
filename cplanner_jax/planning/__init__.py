"""Ego policies from learned planners: `policy(params, observation, rng) ->
Action` for every model kind and sampler, and K-candidate selection (the
closed loop that calls them is `evaluation.make_batch_rollout`)."""

from cplanner_jax.planning.candidates import CandidateCost
from cplanner_jax.planning.candidates import candidate_costs
from cplanner_jax.planning.candidates import select_plan
from cplanner_jax.planning.policy import PolicyConfig
from cplanner_jax.planning.policy import choose_action
from cplanner_jax.planning.policy import make_policy
from cplanner_jax.planning.policy import multistep_taus
from cplanner_jax.planning.policy import sample_from_encoding
from cplanner_jax.planning.policy import sample_plans

__all__ = ['CandidateCost', 'PolicyConfig', 'candidate_costs',
           'choose_action', 'make_policy',
           'multistep_taus', 'sample_from_encoding', 'sample_plans',
           'select_plan']
