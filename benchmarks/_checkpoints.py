"""How the diagnostics that read a plan's own first step load a checkpoint."""

from __future__ import annotations

import ml_collections

from cplanner_jax import evaluation


def load_plan_step_policy(kind: str, path: str) -> evaluation.LoadedPolicy:
  """The `kind` planner of the workdir `path` at its method's default
  sampler, one candidate, with the acceleration limit off: these
  benchmarks measure the step the plan itself asks for, which the limit
  (`planning.PolicyConfig.max_accel`) would cap."""
  return evaluation.load_learned_policy(ml_collections.ConfigDict({
      'name': kind, 'checkpoint': path, 'steps': None,
      'num_candidates': 1, 'max_accel': 0.0}))
