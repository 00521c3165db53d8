"""The three consistency losses, the EDM loss, pseudo-Huber and masks."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import gaussian_helpers
from cplanner_jax import generative

SCHEDULE = generative.KarrasSchedule()
B, D = 512, 6
A = 0.5 * jax.random.normal(jax.random.PRNGKey(0), (B, D))
RNG = jax.random.PRNGKey(1)
CONFIGS = {
    'recon': generative.ConsistencyConfig(loss='recon'),
    'ict': generative.ConsistencyConfig(
        loss='ict', ict=generative.ICTConfig(total_steps=800)),
    'distill': generative.ConsistencyConfig(loss='distill'),
    'distill_huber': generative.ConsistencyConfig(
        loss='distill',
        distill=generative.DistillConfig(distance='pseudo_huber')),
}


def _params(seed=2):
  k1, k2 = jax.random.split(jax.random.PRNGKey(seed))
  return {'w': 1.0 + 0.3 * jax.random.normal(k1, (D,)),
          'b': 0.3 * jax.random.normal(k2, (D,))}


def _fn(params):
  """A consistency function of an elementwise network: entry j of the
  output depends on entry j of the input only, so masking entry j must
  remove it from the loss entirely."""
  def net(x_scaled, t_input):
    return (params['w'] * jnp.tanh(x_scaled) + params['b'] +
            1e-3 * t_input[..., None])
  return lambda x, t: generative.consistency_function(net, x, t, SCHEDULE)


TEACHER = gaussian_helpers.denoiser(0.0, 0.5)


def _loss(name, params, a=A, mask=None, step=500):
  config = CONFIGS[name]
  target = _fn(_params(seed=3)) if config.loss == 'distill' else None
  return generative.consistency_loss(
      _fn(params), target, a, RNG, step=step, config=config,
      teacher_denoiser=TEACHER, mask=mask)[0]


def test_pseudo_huber_hand_value():
  x = jnp.array([[3.0, 4.0], [0.0, 0.0]])
  y = jnp.zeros((2, 2))
  # c = (1 / sqrt(2)) sqrt(2) = 1: sqrt(25 + 1) - 1; and 0 at x = y.
  np.testing.assert_allclose(generative.pseudo_huber(x, y, 1 / math.sqrt(2)),
                             [math.sqrt(26) - 1, 0.0], rtol=1e-6)
  # iCT's c for dim 2: 0.00054 sqrt(2); a masked entry leaves the norm and
  # the dimension: (3, 4, 12) with the 12 masked is the (3, 4) case.
  c = 0.00054 * math.sqrt(2)
  got = generative.pseudo_huber(jnp.array([3.0, 4.0, 12.0]), jnp.zeros(3),
                                0.00054, mask=jnp.array([1, 1, 0]))
  np.testing.assert_allclose(got, math.sqrt(25 + c * c) - c, rtol=1e-6)


@pytest.mark.parametrize('name', sorted(CONFIGS))
def test_masks_remove_entries_from_every_loss(name):
  params = _params()
  mask = jnp.ones((B, D)).at[:, 4:].set(0).at[:B // 2, 2].set(0)
  base = _loss(name, params, mask=mask)
  # Whatever sits in a masked entry changes nothing...
  wild = jnp.where(mask > 0, A, 37.0)
  np.testing.assert_allclose(_loss(name, params, a=wild, mask=mask), base,
                             rtol=1e-5)
  # ...and entries masked in every sample get no gradient at all.
  grads = jax.grad(lambda p: _loss(name, p, mask=mask))(params)
  np.testing.assert_array_equal(grads['w'][4:], 0.0)
  np.testing.assert_array_equal(grads['b'][4:], 0.0)
  assert bool(jnp.all(grads['w'][:4] != 0))
  # An all-ones mask is no mask; a per-sample mask [B] is that row's mask.
  np.testing.assert_allclose(_loss(name, params, mask=jnp.ones((B, D))),
                             _loss(name, params), rtol=1e-6)
  rows = jnp.arange(B) % 3 != 0
  np.testing.assert_allclose(
      _loss(name, params, mask=rows),
      _loss(name, params, mask=jnp.broadcast_to(rows[:, None], (B, D))),
      rtol=1e-6)


@pytest.mark.parametrize('log_uniform_share', [0.0, None])
def test_edm_loss_masks_and_its_optimum_is_one(log_uniform_share):
  # For data N(0, sd^2) the ideal denoiser's error is the posterior
  # variance sd^2 sigma^2 / (sd^2 + sigma^2), which the EDM weight
  # (sigma^2 + sd^2) / (sigma sd)^2 turns into exactly 1 at every sigma:
  # under EDM's lognormal alone (share 0) and the default mixture (None).
  config = (generative.EDMConfig() if log_uniform_share is None else
            generative.EDMConfig(log_uniform_share=log_uniform_share))
  a = 0.5 * jax.random.normal(jax.random.PRNGKey(5), (20_000, D))
  loss, aux = generative.edm_loss(TEACHER, a, RNG, config)
  np.testing.assert_allclose(float(loss), 1.0, rtol=0.02)
  if log_uniform_share == 0:
    assert 0.1 < float(aux['mean_sigma']) < 1.0  # exp(-1.2 + 1.2^2 / 2) = 0.5
  mask = jnp.ones(a.shape).at[:, 3:].set(0)
  masked = generative.edm_loss(TEACHER, jnp.where(mask > 0, a, 9.0), RNG,
                               config, mask=mask)[0]
  np.testing.assert_allclose(masked, generative.edm_loss(
      TEACHER, a, RNG, config, mask=mask)[0], rtol=1e-6)


def _record(seen, out=None):
  """A consistency 'function' that records its times (eager mode)."""
  def fn(x, t):
    seen.append(np.asarray(t))
    return x if out is None else out(x, t)
  return fn


@pytest.mark.parametrize('t_max_share', [0.0, None])
def test_recon_draws_every_boundary_but_eps(t_max_share):
  # Share 0: the paper's draws; None: the default share at T on top.
  config = (CONFIGS['recon'] if t_max_share is None else
            generative.ConsistencyConfig(
                loss='recon',
                recon=generative.ReconConfig(t_max_share=t_max_share)))
  share = config.recon.t_max_share
  seen = []
  a = jnp.zeros((40_000, 1))
  loss, aux = generative.recon_loss(_record(seen), None, a, RNG, step=0,
                                    config=config)
  t, = seen
  boundaries = np.asarray(generative.karras_boundaries(SCHEDULE))
  np.testing.assert_array_equal(np.unique(t), boundaries[1:])
  counts = np.unique(t, return_counts=True)[1]
  # uniform over 39 values (T's own share aside)
  assert counts[:-1].min() > 0.8 * (1 - share) * 40_000 / 39
  assert counts[-1] > 0.8 * (share + (1 - share) / 39) * 40_000
  # f = x returns the noisy input: L1 = E|t z| = t sqrt(2 / pi).
  np.testing.assert_allclose(float(loss),
                             np.mean(t) * math.sqrt(2 / math.pi), rtol=0.03)
  assert int(aux['num_scales']) == 40


def test_ict_pairs_weight_and_stop_gradient():
  seen = []
  config = CONFIGS['ict']
  # Output t in every entry: student - teacher = (t_hi - t_lo) per entry.
  fn = _record(seen, lambda x, t: jnp.broadcast_to(t[..., None], x.shape))
  a = jnp.zeros((4096, D))
  step = 250  # K' = 100: stage 2, N = 41
  loss, aux = generative.ict_loss(fn, None, a, RNG, step=step, config=config)
  assert int(aux['num_scales']) == 41
  t_lo, t_hi = seen  # the teacher runs first
  grid = np.asarray(generative.karras_boundaries(
      generative.KarrasSchedule(num_steps=41)))
  idx = np.abs(grid[None] - t_lo[:, None]).argmin(axis=1)
  np.testing.assert_allclose(t_lo, grid[idx], rtol=2e-6)
  np.testing.assert_allclose(t_hi, grid[idx + 1], rtol=2e-6)
  dt = t_hi - t_lo
  c = 0.00054 * math.sqrt(D)
  want = np.mean((np.sqrt(dt ** 2 * D + c ** 2) - c) / dt)
  np.testing.assert_allclose(float(loss), want, rtol=1e-4)
  # The teacher is the student under stop_gradient: the gradient equals the
  # one with the teacher's parameters frozen explicitly.
  params = _params()

  def frozen_teacher(p):
    return generative.ict_loss(
        _fn(p), _fn(jax.lax.stop_gradient(p)), A, RNG, step=step,
        config=config)[0]

  def student_teacher(p):
    return generative.ict_loss(_fn(p), None, A, RNG, step=step,
                               config=config)[0]

  g1, g2 = jax.grad(student_teacher)(params), jax.grad(frozen_teacher)(params)
  np.testing.assert_allclose(g1['w'], g2['w'], rtol=1e-6)


def test_distill_with_the_exact_teacher_and_target_is_near_zero():
  # Data N(mu, 0.5^2): the ideal denoiser, and the exact consistency
  # function as both student and target. The only error left is the
  # teacher's one ODE step: Heun's is far below Euler's.
  mu = 0.2
  a = mu + 0.5 * jax.random.normal(jax.random.PRNGKey(7), (4096, D))
  exact = gaussian_helpers.consistency_fn(mu, 0.5, SCHEDULE.eps)
  teacher = gaussian_helpers.denoiser(mu, 0.5)
  losses = {}
  for solver in ('euler', 'heun'):
    config = generative.ConsistencyConfig(
        loss='distill', distill=generative.DistillConfig(solver=solver))
    losses[solver] = float(generative.distill_loss(
        exact, exact, a, RNG, step=0, config=config,
        teacher_denoiser=teacher)[0])
  wrong = float(generative.distill_loss(
      lambda x, t: x, exact, a, RNG, step=0, config=CONFIGS['distill'],
      teacher_denoiser=teacher)[0])
  print('distill loss of the exact model', losses, 'of f = x', wrong)
  assert losses['heun'] < 1e-6 and losses['heun'] < losses['euler'] / 10
  assert wrong > 1.0


def test_distill_needs_a_target_and_a_teacher():
  with pytest.raises(ValueError, match='target_fn.*teacher_denoiser'):
    generative.consistency_loss(_fn(_params()), None, A, RNG, step=0,
                                config=CONFIGS['distill'])


@pytest.mark.parametrize('name', sorted(CONFIGS))
def test_losses_jit_with_a_traced_step(name):
  @jax.jit
  def loss_and_grad(params, a, rng, step):
    return jax.value_and_grad(lambda p: _loss(name, p, a=a, step=step))(
        params)

  params = _params()
  value, grads = loss_and_grad(params, A, RNG, jnp.int32(500))
  np.testing.assert_allclose(value, _loss(name, params), rtol=1e-5)
  assert all(bool(jnp.all(jnp.isfinite(g))) for g in jax.tree.leaves(grads))
  # Leading dims beyond [B] are samples too: the same samples folded into
  # [4, B / 4] draw the same noise and times, so the loss is the same.
  folded = _loss(name, params, a=A.reshape(4, B // 4, D))
  np.testing.assert_allclose(folded, _loss(name, params), rtol=1e-5)
