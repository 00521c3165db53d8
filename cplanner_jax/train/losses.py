"""The training loss of every planner kind, on in-graph samples.

  'consistency': `generative.consistency_loss` ('recon', the paper's L1, or
      'ict' / 'distill'), through `c_skip a + c_out F`;
  'diffusion':   `generative.edm_loss` on the same DiT network F;
  'mlp', 'plant': L1 regression of the normalised expert steps (PlanT's
      waypoint loss).

The scene is encoded once per sample (with dropout when training) and
shared by every network call of the loss.
"""

from __future__ import annotations

from typing import Any, Optional

import jax
import jax.numpy as jnp

from cplanner_jax import generative
from cplanner_jax.generative import _util
from cplanner_jax.models import Planner
from cplanner_jax.models import actions as actions_lib
from cplanner_jax.models.planner import REGRESSION_KINDS
from cplanner_jax.planning import policy as policy_lib
from cplanner_jax.train.samples import Samples


def _encode(planner: Planner, params, observation, rng, deterministic):
  rngs = None if deterministic else {'dropout': rng}
  return planner.apply({'params': params}, observation, deterministic,
                       method=Planner.encode, rngs=rngs)


def check_weighted(planner: Planner,
                    generative_config: generative.GenerativeConfig,
                    field: str) -> None:
  """Weights reach the regression, EDM and 'recon' losses as the weights of
  their means; 'ict' and 'distill' average per sample and would drop them."""
  if (planner.kind not in REGRESSION_KINDS and planner.kind != 'diffusion'
      and generative_config.consistency.loss != 'recon'):
    raise ValueError(f'{field}: only the regression, EDM and \'recon\' '
                     'consistency losses weight their terms, not '
                     f'{generative_config.consistency.loss!r}')


def planner_loss(planner: Planner,
                 generative_config: generative.GenerativeConfig,
                 params: Any, samples: Samples, rng: jax.Array, *,
                 step: jax.Array, target_params: Optional[Any] = None,
                 teacher: Optional[tuple[Planner, Any]] = None,
                 deterministic: bool = False,
                 action_weights: tuple[float, float, float] = (1.0, 1.0,
                                                               1.0)):
  """(loss [], aux dict of scalars) of `samples [B, F]`.

  Args:
    planner: the trained planner (its `kind` picks the loss).
    generative_config: schedules and the consistency loss switch.
    params: the trained parameters (differentiate through this argument).
    samples: from `samples.make_samples`.
    rng: PRNG key (noise, times, dropout).
    step: [] int, the optimiser step (iCT's curriculum).
    target_params: 'distill': the EMA target network's parameters.
    teacher: 'distill': (the trained diffusion planner, its parameters).
    deterministic: no dropout (evaluation of the loss).
    action_weights: the loss's weight of each action dimension (dx, dy,
      dyaw), at every horizon step; the loss is the weighted mean. Not
      the 'ict' or 'distill' consistency losses (their per-sample weighting
      ignores it: refused unless all 1).
  """
  k_drop, k_loss, k_teacher = jax.random.split(rng, 3)
  a = actions_lib.flatten(samples.targets)  # [B, F, A]
  mask = jnp.repeat(samples.mask, actions_lib.ACTION_DIM, axis=-1)
  if tuple(action_weights) != (1.0, 1.0, 1.0):
    check_weighted(planner, generative_config, 'config.action_loss_weights')
    horizon = samples.targets.shape[-2]
    mask = mask * jnp.tile(jnp.asarray(action_weights, jnp.float32),
                           horizon)
  # Per-sample weights (1 unless `data.at_rest_weight` says otherwise).
  mask = mask * samples.weight[..., None]
  encoding = _encode(planner, params, samples.observation, k_drop,
                     deterministic)
  if planner.kind in REGRESSION_KINDS:
    prediction = planner.apply({'params': params}, encoding,
                               method=Planner.regress)
    loss = _util.mean_over(jnp.abs(prediction - a), mask.astype(jnp.float32))
    return loss, {}
  if planner.kind == 'diffusion':
    denoiser = policy_lib.denoiser_fn(planner, params, encoding,
                                      generative_config.edm)
    return generative.edm_loss(denoiser, a, k_loss, generative_config.edm,
                               mask)
  config = generative_config.consistency
  student = policy_lib.consistency_fn(planner, params, encoding,
                                      config.schedule)
  target_fn = teacher_denoiser = None
  if config.loss == 'distill':
    if target_params is None or teacher is None:
      raise ValueError("consistency loss 'distill' needs the EMA target "
                       'parameters and a trained diffusion teacher '
                       '(config.train.teacher_checkpoint)')
    target_encoding = _encode(planner, target_params, samples.observation,
                              k_drop, deterministic)
    target_fn = policy_lib.consistency_fn(planner, target_params,
                                          target_encoding, config.schedule)
    teacher_planner, teacher_params = teacher
    teacher_encoding = _encode(teacher_planner, teacher_params,
                               samples.observation, k_teacher, True)
    teacher_denoiser = policy_lib.denoiser_fn(
        teacher_planner, teacher_params, teacher_encoding,
        generative_config.edm)
  loss, aux = generative.consistency_loss(
      student, target_fn, a, k_loss, step=step, config=config,
      teacher_denoiser=teacher_denoiser, mask=mask)
  return loss, aux
