"""Consistency models (Song et al. 2023): parametrisation, losses, samplers.

A network is `net(x_scaled [..., D], t_input [...]) -> [..., D]`, seeing
only c_in(t) x and `time_input(t)`; a consistency function is
`fn(x [..., D], t [...]) -> [..., D]`, normally
`lambda x, t: consistency_function(net, x, t, schedule)` closed over the
parameters (and the scene). Losses and samplers take consistency functions,
so `jax.grad` over the student's parameters works from outside through that
closure, and nothing here knows about a network's modules.

The three losses share one signature and one switch, `ConsistencyConfig.loss`:

* 'recon', the paper's: L1(f(a + t_{n+1} z, t_{n+1}), a), n uniform over
  0 .. N - 2, i.e. t_{n+1} uniform over the N - 1 boundaries t_1 .. t_{N-1}
  (t_0 = eps is left out: f(x, eps) = x makes the loss 0 there). The
  paper's 1-based t_{m+1}, m = 1 .. T - 1, is the same set. A share
  `config.recon.t_max_share` of the samples is put at t = T instead, the
  only time one-step sampling queries (0: the paper's). It regresses x0,
  so at T (SNR ~ 0.006) its optimum f(x_T, T) tends to the conditional
  median of a: one-step samples may collapse between modes
  (`docs/CONSISTENCY.md`).
* 'ict', improved consistency training (Song & Dhariwal 2023):
  1 / (t_{n+1} - t_n) * pseudo_huber(f(a + t_{n+1} z, t_{n+1}),
  stopgrad f(a + t_n z, t_n)), the same z, n from the discretised lognormal
  over N(k) boundaries (curriculum in the step k). The teacher is the
  student itself under stop_gradient (`target_fn=None`); the trainer keeps
  an EMA of the student for evaluation only.
* 'distill', consistency distillation: the target is the EMA (target)
  network's output at t_n of x_{t_n}, the teacher EDM denoiser's one ODE
  step (Heun by default, `DistillConfig.solver`) from x_{t_{n+1}} = a +
  t_{n+1} z, n uniform over 0 .. N - 2 on the N Karras boundaries; the
  trainer updates the target network as an EMA of the student.

Masks: `mask` ([..., D] per entry or [...] per sample, 1 = keep) drops
entries (e.g. horizon steps past the end of the log). 'recon' and 'distill'
with 'l2' average over unmasked entries; per-sample distances (pseudo-Huber)
sum over the sample's unmasked entries, with c scaled by the sqrt of their
number, and average over samples that have any.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp

from cplanner_jax.generative import _util
from cplanner_jax.generative import edm
from cplanner_jax.generative import schedules
from cplanner_jax.generative.config import ConsistencyConfig
from cplanner_jax.generative.config import KarrasSchedule

Net = Callable[[jax.Array, jax.Array], jax.Array]
ConsistencyFn = Callable[[jax.Array, jax.Array], jax.Array]


def consistency_scalings(t: jax.Array, schedule: KarrasSchedule):
  """The boundary-condition preconditioning at t ([...]).

  Returns:
    (c_skip, c_out, c_in), each [...] float32:
    c_skip = sd^2 / ((t - eps)^2 + sd^2), c_out = sd (t - eps) / sqrt(sd^2
    + t^2), c_in = 1 / sqrt(t^2 + sd^2). At t = eps (float32) c_skip is 1
    and c_out 0 exactly.
  """
  t = jnp.asarray(t, jnp.float32)
  sd, eps = schedule.sigma_data, schedule.eps
  c_skip = sd ** 2 / ((t - eps) ** 2 + sd ** 2)
  c_out = sd * (t - eps) / jnp.sqrt(sd ** 2 + t ** 2)
  c_in = 1.0 / jnp.sqrt(t ** 2 + sd ** 2)
  return c_skip, c_out, c_in


def time_input(t: jax.Array, schedule: KarrasSchedule) -> jax.Array:
  """The network's time feature, `schedule.time_scale * ln t` (250 ln t).

  250 ln t (openai's consistency models: 1000 * 0.25 ln t) rather than
  EDM's 0.25 ln t: the feature goes through a sinusoidal embedding with
  max period 10000, built for DDPM's integer steps 0..1000. Over
  t in [0.002, 80], 0.25 ln t spans 2.6, less than half a turn of the
  fastest frequency, so most channels are constant; 250 ln t spans 2650,
  which the embedding's frequencies resolve, down to neighbouring iCT
  boundaries at N = 1281 (ln-ratio ~ 0.01 -> 2.5 apart).

  Args:
    t: [...] times in [eps, T].

  Returns:
    [...] float32.
  """
  return schedule.time_scale * jnp.log(jnp.asarray(t, jnp.float32))


def consistency_function(net: Net, x: jax.Array, t: jax.Array,
                         schedule: KarrasSchedule) -> jax.Array:
  """f(x, t) = c_skip(t) x + c_out(t) net(c_in(t) x, time_input(t)).

  Args:
    net: `net(x_scaled [..., D], t_input [...]) -> [..., D]`.
    x: [..., D] noisy input at time t.
    t: [] or [...] times in [eps, T].
    schedule: eps, sigma_data and the time feature's scale.

  Returns:
    [..., D], x's dtype; f(x, eps) = x bit for bit (for a finite net).
  """
  t = _util.per_sample(t, x)
  c_skip, c_out, c_in = consistency_scalings(t, schedule)
  out = net(c_in[..., None] * x, time_input(t, schedule))
  return (c_skip[..., None] * x + c_out[..., None] * out).astype(x.dtype)


def pseudo_huber(x: jax.Array, y: jax.Array, c_scale: float,
                 mask: jax.Array | None = None) -> jax.Array:
  """sqrt(||x - y||^2 + c^2) - c over the last axis, c = c_scale sqrt(dim).

  Args:
    x, y: [..., D].
    c_scale: iCT's 0.00054.
    mask: None, [..., D] or [...]; dim counts the unmasked entries.

  Returns:
    [...] float32 (0 for a sample without unmasked entries).
  """
  m = _util.entry_mask(mask, x)
  sq = jnp.sum(jnp.where(m > 0, (x - y) ** 2, 0.0), axis=-1)
  c = c_scale * jnp.sqrt(jnp.sum(m, axis=-1))
  return jnp.sqrt(sq + c ** 2) - c


def _per_sample_mean(values: jax.Array, mask: jax.Array | None,
                     a: jax.Array) -> jax.Array:
  """Mean of [...] per-sample values over samples with unmasked entries."""
  has_any = jnp.max(_util.entry_mask(mask, a), axis=-1)
  return _util.mean_over(values, has_any)


def _uniform_pair(rng, a, schedule):
  """(t_n, t_{n+1}), [...] each, n uniform over 0 .. N - 2."""
  boundaries = schedules.karras_boundaries(schedule)
  n = jax.random.randint(rng, a.shape[:-1], 0, schedule.num_steps - 1)
  return boundaries[n], boundaries[n + 1]


def recon_times(rng: jax.Array, a: jax.Array,
                config: ConsistencyConfig) -> jax.Array:
  """The 'recon' loss's times, `[...]` for actions `a [..., D]`: T with
  probability `config.recon.t_max_share`, else uniform over the boundaries
  t_1 .. t_{N-1}. With a share of 0 they are the paper's draws, bit for
  bit (the share's own uniforms come from a key folded off `rng`)."""
  _, t = _uniform_pair(rng, a, config.schedule)
  share = config.recon.t_max_share
  if share == 0:
    return t
  at_t_max = jax.random.uniform(jax.random.fold_in(rng, 1), t.shape) < share
  return jnp.where(at_t_max, jnp.float32(config.schedule.t_max), t)


def recon_loss(student_fn: ConsistencyFn, target_fn: ConsistencyFn | None,
               a: jax.Array, rng: jax.Array, *, step: jax.Array,
               config: ConsistencyConfig, teacher_denoiser=None,
               mask: jax.Array | None = None):
  """The paper's loss: mean |f(a + t z, t) - a|, t from `recon_times`.

  `target_fn`, `step` and `teacher_denoiser` are unused (one signature for
  all losses; see `consistency_loss`).
  """
  del target_fn, step, teacher_denoiser
  k_t, k_z = jax.random.split(rng)
  t = recon_times(k_t, a, config)
  z = jax.random.normal(k_z, a.shape, jnp.float32)
  err = jnp.abs(student_fn(a + t[..., None] * z, t) - a)
  loss = _util.mean_over(err, _util.entry_mask(mask, a))
  return loss, {'mean_t': jnp.mean(t),
                'num_scales': jnp.int32(config.schedule.num_steps)}


def ict_loss(student_fn: ConsistencyFn, target_fn: ConsistencyFn | None,
             a: jax.Array, rng: jax.Array, *, step: jax.Array,
             config: ConsistencyConfig, teacher_denoiser=None,
             mask: jax.Array | None = None):
  """iCT: weighted pseudo-Huber between adjacent boundaries, same noise.

  `target_fn=None` (iCT) makes the teacher the student itself; any target
  is evaluated under stop_gradient (passing an EMA network gives the
  original CT). `teacher_denoiser` is unused.
  """
  del teacher_denoiser
  ict, schedule = config.ict, config.schedule
  k_n, k_z = jax.random.split(rng)
  num_scales = schedules.ict_num_scales(step, ict)
  boundaries = schedules.karras_boundaries_padded(schedule, num_scales,
                                                  ict.max_num_scales)
  n = schedules.sample_lognormal_index(k_n, boundaries, num_scales,
                                       ict.p_mean, ict.p_std, a.shape[:-1])
  t_lo, t_hi = boundaries[n], boundaries[n + 1]
  z = jax.random.normal(k_z, a.shape, jnp.float32)
  teacher = student_fn if target_fn is None else target_fn
  target = jax.lax.stop_gradient(teacher(a + t_lo[..., None] * z, t_lo))
  student = student_fn(a + t_hi[..., None] * z, t_hi)
  dist = pseudo_huber(student, target, ict.huber_c_scale, mask)
  loss = _per_sample_mean(dist / (t_hi - t_lo), mask, a)
  return loss, {'mean_t': jnp.mean(t_hi), 'num_scales': num_scales}


def distill_loss(student_fn: ConsistencyFn, target_fn: ConsistencyFn,
                 a: jax.Array, rng: jax.Array, *, step: jax.Array,
                 config: ConsistencyConfig, teacher_denoiser=None,
                 mask: jax.Array | None = None):
  """Consistency distillation: d(f(x_{n+1}, t_{n+1}), f^-(x^_n, t_n)).

  x_{n+1} = a + t_{n+1} z; x^_n is the teacher denoiser's ODE step to t_n
  (`config.distill.solver`); f^- is `target_fn` (the EMA network) under
  stop_gradient. `step` is unused.
  """
  del step
  if target_fn is None or teacher_denoiser is None:
    raise ValueError("loss='distill' needs target_fn (the EMA network) and "
                     'teacher_denoiser (the trained EDM denoiser)')
  distill = config.distill
  k_t, k_z = jax.random.split(rng)
  t_lo, t_hi = _uniform_pair(k_t, a, config.schedule)
  x_hi = a + t_hi[..., None] * jax.random.normal(k_z, a.shape, jnp.float32)
  x_lo = jax.lax.stop_gradient(
      edm.ode_step(teacher_denoiser, x_hi, t_hi, t_lo, distill.solver))
  target = jax.lax.stop_gradient(target_fn(x_lo, t_lo))
  student = student_fn(x_hi, t_hi)
  if distill.distance == 'l2':
    loss = _util.mean_over((student - target) ** 2,
                           _util.entry_mask(mask, a))
  else:
    loss = _per_sample_mean(
        pseudo_huber(student, target, distill.huber_c_scale, mask), mask, a)
  return loss, {'mean_t': jnp.mean(t_hi),
                'num_scales': jnp.int32(config.schedule.num_steps)}


LOSSES = {'recon': recon_loss, 'ict': ict_loss, 'distill': distill_loss}


def consistency_loss(student_fn: ConsistencyFn,
                     target_fn: ConsistencyFn | None, a: jax.Array,
                     rng: jax.Array, *, step: jax.Array,
                     config: ConsistencyConfig,
                     teacher_denoiser: edm.Denoiser | None = None,
                     mask: jax.Array | None = None):
  """The loss that `config.loss` names.

  Args:
    student_fn: `f(x [..., D], t [...])`, the trained consistency function
      closed over its parameters (differentiate from outside).
    target_fn: 'ict': None (the student, stop_gradient); 'distill': the EMA
      target network's consistency function; 'recon': unused.
    a: [..., D] clean actions, normally [B, D] (a flattened chunk).
    rng: PRNG key.
    step: [] int, the optimiser step (iCT's curriculum).
    config: the loss and its settings (static).
    teacher_denoiser: 'distill' only: the EDM denoiser `D(x, sigma)`.
    mask: None, [..., D] or [...]; 0 = entry (or sample) ignored.

  Returns:
    (loss [] float32, aux): aux = {'mean_t': [], 'num_scales': [] int32}.
  """
  return LOSSES[config.loss](student_fn, target_fn, a, rng, step=step,
                             config=config,
                             teacher_denoiser=teacher_denoiser, mask=mask)


def sample_onestep(fn: ConsistencyFn, rng: jax.Array, shape: tuple[int, ...],
                   schedule: KarrasSchedule) -> jax.Array:
  """One-step sampling a = f(T z, T), z ~ N(0, I).

  Args:
    fn: the consistency function (closed over parameters and scene).
    rng: PRNG key.
    shape: [..., D]; K candidates per scene are just a bigger batch.

  Returns:
    [*shape] float32.
  """
  z = jax.random.normal(rng, shape, jnp.float32)
  return fn(schedule.t_max * z, _util.per_sample(schedule.t_max, z))


def sample_multistep(fn: ConsistencyFn, rng: jax.Array,
                     shape: tuple[int, ...], schedule: KarrasSchedule,
                     taus: jax.Array,
                     guide: Callable[[jax.Array], jax.Array] | None = None,
                     ) -> jax.Array:
  """Multistep sampling: x = f(T z, T); per tau: x = f(x + sqrt(tau^2 -
  eps^2) z', tau).

  Args:
    fn: the consistency function.
    rng: PRNG key.
    shape: [..., D].
    schedule: T and eps.
    taus: [M] times in (eps, T], normally descending (M + 1 calls of fn).
    guide: optional `x -> x` applied to each denoised x before it is
      re-noised and to the final one (e.g. a <- a - eta grad E(a)).

  Returns:
    [*shape] float32.
  """
  guide = guide or (lambda x: x)
  k0, k_steps = jax.random.split(rng)
  x = guide(sample_onestep(fn, k0, shape, schedule))
  taus = jnp.asarray(taus, jnp.float32)
  keys = jax.random.split(k_steps, taus.shape[0])

  def step(x, inputs):
    tau, key = inputs
    z = jax.random.normal(key, shape, jnp.float32)
    noisy = x + jnp.sqrt(tau ** 2 - schedule.eps ** 2) * z
    return guide(fn(noisy, _util.per_sample(tau, x))), None

  x, _ = jax.lax.scan(step, x, (taus, keys))
  return x
