"""Learned planners as ego policies: `policy(params, observation, rng) ->
Action`, called inside the jitted closed-loop `lax.scan`.

Per planning step the scene is encoded once; then, by the planner's kind:
  * 'consistency': one-step sampling `f(T z, T)` (the paper), or multistep
    with chosen times (`PolicyConfig.steps > 1`);
  * 'diffusion': DPM-Solver++(2M) on the EDM denoiser (`steps`, default 10);
  * 'mlp', 'plant': the regression heads.
With `num_candidates = K > 1` the generative kinds draw K plans in one
batched decoder call (the encoding is broadcast, never recomputed), score
them from the observation (`candidates.py`) and keep the cheapest. The
first step of the plan is executed, and the policy replans every step.
`params` is an argument, so a new checkpoint does not recompile.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import jax
import jax.numpy as jnp

from cplanner_jax import generative
from cplanner_jax import tokenize
from cplanner_jax.models import Planner
from cplanner_jax.models import actions as actions_lib
from cplanner_jax.models.planner import GENERATIVE_KINDS
from cplanner_jax.planning import candidates as candidates_lib
from cplanner_jax.sim.dynamics import base as dynamics_base
from cplanner_jax.tokenize.tokens import Observation

Policy = Callable[[Any, Observation, jax.Array], dynamics_base.Action]


@dataclasses.dataclass(frozen=True)
class PolicyConfig:
  """How a planner is sampled in closed loop (`config.policy` fields).

  Attributes:
    steps: sampler steps: consistency 1 (the paper, one step) or more
      (multistep at the Karras boundaries `taus`, or evenly spread ones);
      diffusion: DPM-Solver++(2M) denoiser calls (10 in the paper's
      comparison). Ignored by the regression kinds.
    num_candidates: K plans per step, scored and the cheapest executed; 1
      is the paper.
    candidate_cost: the cost weights.
    taus: consistency multistep times (descending, in (eps, T)); empty:
      `steps - 1` Karras boundaries spread evenly between T and eps.
    max_accel: m/s^2; the executed step's dx is at most the ego's own speed
      x dt plus max_accel dt^2 (`limit_acceleration`). 0 (the default)
      executes the plan's step as it is, as the paper does. At 2 (just
      above every generated log's SDC acceleration, at most 1.6 m/s^2) the
      one-step and MLP planners collide less from rest, and DPM-10 diffusion
      loses a third of its progress (docs/results/collisions.md, "A
      seventh").
  """

  steps: int = 1
  num_candidates: int = 1
  candidate_cost: candidates_lib.CandidateCost = (
      candidates_lib.CandidateCost())
  taus: tuple[float, ...] = ()
  max_accel: float = 0.0

  def __post_init__(self):
    if self.steps < 1:
      raise ValueError(f'policy.steps={self.steps}: expected >= 1')
    if self.num_candidates < 1:
      raise ValueError(f'policy.num_candidates={self.num_candidates}: '
                       'expected >= 1')
    if self.max_accel < 0:
      raise ValueError(f'policy.max_accel={self.max_accel}: expected >= 0 '
                       '(0 = off)')


def multistep_taus(schedule: generative.KarrasSchedule, steps: int
                   ) -> jax.Array:
  """`steps - 1` descending Karras boundaries strictly inside (eps, T),
  evenly spaced in index: the re-noising times of multistep sampling."""
  boundaries = generative.karras_boundaries(schedule)  # ascending
  num = boundaries.shape[0]
  picks = [round((num - 1) * (1 - i / steps)) for i in range(1, steps)]
  picks = [min(max(p, 1), num - 2) for p in picks]
  return boundaries[jnp.asarray(picks, jnp.int32)]


def decoder_net(planner: Planner, params: Any, encoding: Any):
  """The network F of a generative planner on one scene encoding:
  `net(x_scaled [*b, *c, A], t_input [*b, *c])`."""
  return lambda x, t: planner.apply({'params': params}, encoding, x, t,
                                    method=Planner.decode_network)


def consistency_fn(planner: Planner, params: Any, encoding: Any,
                   schedule: generative.KarrasSchedule):
  """The consistency function `f(x, t)` of a planner on an encoding."""
  net = decoder_net(planner, params, encoding)
  return lambda x, t: generative.consistency_function(net, x, t, schedule)


def denoiser_fn(planner: Planner, params: Any, encoding: Any,
                edm: generative.EDMConfig):
  """The EDM denoiser `D(x, sigma)` of a planner on an encoding."""
  net = decoder_net(planner, params, encoding)
  return lambda x, sigma: generative.edm_denoiser(
      net, x, sigma, edm.sigma_data, edm.c_noise_scale)


def sample_from_encoding(planner: Planner, params: Any, encoding: Any,
                         rng: jax.Array,
                         generative_config: generative.GenerativeConfig,
                         config: PolicyConfig = PolicyConfig()) -> jax.Array:
  """Normalised plans `[..., K, H * 3]` for a scene encoding `[...]` (K = 1
  for the regression kinds): everything a planning step does after
  `Planner.encode`."""
  variables = {'params': params}
  space = planner.action_space
  if planner.kind not in GENERATIVE_KINDS:
    plan = planner.apply(variables, encoding, method=Planner.regress)
    return plan[..., None, :]
  batch = encoding.mask.shape[:-1]
  shape = batch + (config.num_candidates, space.dim)
  if planner.kind == 'consistency':
    schedule = generative_config.consistency.schedule
    fn = consistency_fn(planner, params, encoding, schedule)
    if config.steps == 1:
      return generative.sample_onestep(fn, rng, shape, schedule)
    taus = (jnp.asarray(config.taus, jnp.float32) if config.taus else
            multistep_taus(schedule, config.steps))
    return generative.sample_multistep(fn, rng, shape, schedule, taus)
  denoiser = denoiser_fn(planner, params, encoding, generative_config.edm)
  solver = dataclasses.replace(generative_config.dpm_solver,
                               num_steps=config.steps)
  return generative.sample_dpm_solver(denoiser, rng, shape, solver)


def sample_plans(planner: Planner, params: Any, observation: Observation,
                 rng: jax.Array, generative_config: generative.GenerativeConfig,
                 config: PolicyConfig = PolicyConfig()) -> jax.Array:
  """Normalised plans `[..., K, H * 3]` for observations `[...]`: the scene
  encoded once, then `sample_from_encoding`."""
  encoding = planner.apply({'params': params}, observation,
                           method=Planner.encode)
  return sample_from_encoding(planner, params, encoding, rng,
                              generative_config, config)


def limit_acceleration(step: jax.Array, speed: jax.Array, max_accel: float
                       ) -> jax.Array:
  """`step [..., 3]` (raw DeltaLocal) with dx at most `speed [...]` (m/s) x
  dt + `max_accel` dt^2: at most `max_accel` faster than the ego's own last
  step. DeltaLocal lets a plan leave rest at any speed within one 0.1 s
  step, which no car can; braking is left as planned."""
  dt = dynamics_base.DT
  limit = speed * dt + max_accel * dt * dt
  return step.at[..., 0].set(jnp.minimum(step[..., 0], limit))


def choose_action(planner: Planner, observation: Observation,
                  normalized: jax.Array,
                  config: PolicyConfig = PolicyConfig()
                  ) -> dynamics_base.Action:
  """The executed action: the first step of the plan, or of the cheapest of
  K plans (`[..., K, H * 3]` normalised) for observations `[...]`, with
  `config.max_accel` applied to it.

  Its `info` holds the plans' ego positions in the current ego frame,
  `candidates [..., K, H, 2]` and the executed `plan [..., H, 2]`, for
  rendering (unused outputs cost nothing in a jitted rollout).
  """
  # A residual space and the acceleration limit read the speed; jit drops
  # it for the others.
  speed = tokenize.ego_speed(observation, planner.tokenizer)
  plans = actions_lib.denormalize(actions_lib.unflatten(normalized),
                                  planner.action_space,
                                  ego_speed=speed[..., None, None])
  if plans.shape[-3] > 1:
    plan = candidates_lib.select_plan(observation, plans, planner.tokenizer,
                                      config.candidate_cost)
  else:
    plan = plans[..., 0, :, :]
  step = plan[..., 0, :]
  if config.max_accel:
    step = limit_acceleration(step, speed, config.max_accel)
  info = {'candidates': candidates_lib.plan_poses(plans)[0],
          'plan': candidates_lib.plan_poses(plan)[0]}
  return dynamics_base.Action(data=step,
                              valid=jnp.ones(step.shape[:-1] + (1,), bool),
                              info=info)


def make_policy(planner: Planner,
                generative_config: generative.GenerativeConfig = (
                    generative.GenerativeConfig()),
                config: PolicyConfig = PolicyConfig()) -> Policy:
  """The ego policy of a planner: `policy(params, observation, rng) ->
  Action` (DeltaLocal, data `[..., 3]`)."""

  def policy(params, observation: Observation, rng: jax.Array):
    normalized = sample_plans(planner, params, observation, rng,
                              generative_config, config)
    return choose_action(planner, observation, normalized, config)

  policy.__qualname__ = f'{planner.kind}_policy'
  return policy
