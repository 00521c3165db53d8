"""The optimiser: the learning-rate schedules, AdamW's weight-decay mask,
the EMA's warm-up, and the EMA weights as what validation and the saved
planner use."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import orbax.checkpoint as ocp
import pytest

from cplanner_jax import tokenize
from cplanner_jax.configs import demo as demo_config
from cplanner_jax.configs import training
from cplanner_jax.models import example_observation, make_planner
from cplanner_jax.planning import checkpoint as checkpoints
from cplanner_jax.train import trainer

STEPS = 1000


def _params(kind: str):
  config = training.get_config(kind, 'tiny')
  tok = tokenize.TokenizerConfig.from_config(config.tokenizer)
  planner = make_planner(config.planner, tok)
  return jax.eval_shape(lambda: planner.init(
      jax.random.PRNGKey(0), example_observation((1,), tok)))['params']


def test_the_default_schedule_warms_up_peaks_and_ends_at_one_percent():
  config = training.get_config()
  assert config.optimizer.schedule == 'warmup_cosine'
  peak = config.optimizer.learning_rate
  assert 2e-4 <= peak <= 5e-4
  schedule = trainer.learning_rate_schedule(config, STEPS)
  warmup = round(config.optimizer.warmup_fraction * STEPS)
  assert warmup == 50
  rates = np.array([float(schedule(s)) for s in range(STEPS)])
  assert rates[0] == 0.0
  np.testing.assert_allclose(rates[warmup // 2], peak / 2, rtol=1e-5)
  np.testing.assert_allclose(rates[warmup], peak, rtol=1e-6)
  assert rates.max() == pytest.approx(peak, rel=1e-6)
  assert np.all(np.diff(rates[:warmup + 1]) > 0)
  assert np.all(np.diff(rates[warmup:]) <= 0)
  # The last step taken runs at 1 % of the peak: the weights still move
  # while the EMA averages them (OneCycle ends at 4e-6 % of the peak).
  np.testing.assert_allclose(rates[-1], 0.01 * peak, rtol=1e-4)
  # Half way down the cosine, half way between peak and end.
  middle = warmup + (STEPS - 1 - warmup) // 2
  np.testing.assert_allclose(rates[middle], 0.505 * peak, rtol=2e-3)


def test_the_demo_takes_the_top_of_the_papers_range():
  config = demo_config.get_config()
  assert config.optimizer.schedule == 'warmup_cosine'
  assert config.optimizer.learning_rate == 5e-4
  assert config.optimizer.weight_decay == 0.01
  assert (config.ema_decay, config.ema_warmup) == (0.999, True)


def test_onecycle_remains_available_and_is_what_an_old_config_means():
  config = training.get_config()
  config.optimizer.schedule = 'onecycle'
  opt = config.optimizer
  expected = optax.cosine_onecycle_schedule(
      STEPS, opt.learning_rate, opt.pct_start, opt.div_factor,
      opt.final_div_factor)
  schedule = trainer.learning_rate_schedule(config, STEPS)
  steps = np.arange(0, STEPS, 37)
  np.testing.assert_array_equal([float(schedule(s)) for s in steps],
                                [float(expected(s)) for s in steps])
  # A config.json written before these fields: OneCycle, Adam, fixed EMA.
  del config.optimizer.schedule
  del config.optimizer.weight_decay
  del config.ema_warmup
  legacy = trainer.learning_rate_schedule(config, STEPS)
  assert [float(legacy(s)) for s in steps] == [float(expected(s))
                                               for s in steps]
  assert float(trainer.ema_decay_at(config, 0)) == np.float32(
      config.ema_decay)
  config.optimizer.schedule = 'linear'
  with pytest.raises(ValueError, match=r'config\.optimizer\.schedule'):
    trainer.learning_rate_schedule(config, STEPS)


@pytest.mark.parametrize('kind', ['consistency', 'plant'])
def test_weight_decay_applies_to_weight_matrices_only(kind):
  params = _params(kind)
  mask = trainer.weight_decay_mask(params)
  decayed, kept = [], []
  for (path, _), flag in zip(jax.tree_util.tree_leaves_with_path(params),
                             jax.tree.leaves(mask)):
    (decayed if flag else kept).append(jax.tree_util.keystr(path))
  assert decayed and all(p.endswith("['kernel']") for p in decayed)
  assert not any(p.endswith("['kernel']") for p in kept)
  assert all(p.endswith(("['bias']", "['scale']", "['embedding']",
                         "['position_embedding']", "['cls']"))
             for p in kept), kept
  if kind == 'consistency':
    # Every kind of leaf the brief names is in the right set.
    for name in ("['encoder']['layer_0']['attention_norm']['scale']",
                 "['encoder']['layer_0']['ffn_in']['bias']",
                 "['encoder']['type_embedding']['embedding']",
                 "['encoder']['cls']",
                 "['decoder']['position_embedding']"):
      assert name in kept, name
    for name in ("['encoder']['layer_0']['attention']['query']['kernel']",
                 "['decoder']['block_0']['mlp_in']['kernel']"):
      assert name in decayed, name


def test_adamw_decays_the_masked_leaves_and_nothing_else():
  config = training.get_config()
  config.optimizer.learning_rate = 1e-2
  config.optimizer.weight_decay = 0.1
  config.optimizer.schedule = 'warmup_cosine'
  config.optimizer.warmup_fraction = 0.0
  optimizer = trainer.make_optimizer(
      config, trainer.learning_rate_schedule(config, 10))
  params = {'dense': {'kernel': jnp.ones((2, 3)), 'bias': jnp.ones(3)},
            'norm': {'scale': jnp.ones(3)}, 'embed': {'embedding':
                                                       jnp.ones((4, 3))}}
  zero = jax.tree.map(jnp.zeros_like, params)
  updates, _ = optimizer.update(zero, optimizer.init(params), params)
  # With zero gradients, Adam's step is 0: what is left is the decay.
  np.testing.assert_allclose(updates['dense']['kernel'], -1e-2 * 0.1,
                             rtol=1e-6)
  for leaf in (updates['dense']['bias'], updates['norm']['scale'],
               updates['embed']['embedding']):
    np.testing.assert_array_equal(leaf, 0.0)
  # weight_decay 0 is Adam: no decay anywhere.
  config.optimizer.weight_decay = 0.0
  adam = trainer.make_optimizer(config, trainer.learning_rate_schedule(
      config, 10))
  updates, _ = adam.update(zero, adam.init(params), params)
  assert all(np.all(np.asarray(u) == 0) for u in jax.tree.leaves(updates))


def test_the_ema_warms_up_to_its_decay():
  config = training.get_config()
  assert config.ema_decay == 0.999 and config.ema_warmup
  decays = [float(trainer.ema_decay_at(config, s)) for s in (0, 90, 8990,
                                                             20000)]
  np.testing.assert_allclose(decays, [0.1, 0.91, 0.999, 0.999], rtol=1e-6)
  config.ema_warmup = False
  assert float(trainer.ema_decay_at(config, 0)) == np.float32(0.999)


@pytest.mark.slow
def test_the_saved_planner_is_the_ema_of_the_run(train_config, tmp_path):
  train_config.checkpoint_every = 1  # the last 3 steps' states are kept
  trainer.train(train_config, tmp_path)
  steps = train_config.num_train_steps
  state_manager = checkpoints.manager(tmp_path / checkpoints.CHECKPOINTS,
                                      max_to_keep=3, items=('state',),
                                      read_only=True)

  def state_at(step):
    state = state_manager.restore(step, args=ocp.args.Composite(
        state=ocp.args.StandardRestore()))['state']
    return (checkpoints.as_dict(state['params']),
            checkpoints.as_dict(state['ema_params']))

  raw, ema = state_at(steps)
  _, previous_ema = state_at(steps - 1)
  _, loaded, _ = checkpoints.load_planner(tmp_path)
  # load_planner reads the best checkpoint (the last validation, at the
  # final step here), which the trainer saved from the EMA; so is what it
  # validated (`validate(state.ema_params)`).
  assert (tmp_path / checkpoints.BEST / str(steps)).is_dir()
  jax.tree.map(np.testing.assert_array_equal, checkpoints.as_dict(loaded),
               ema)
  assert any(jax.tree.leaves(jax.tree.map(
      lambda a, b: bool(np.any(a != b)), ema, raw)))
  # The run's config.json holds the action statistics it trained with.
  _, _, saved = checkpoints.load_planner(tmp_path)
  assert saved.planner.action.standardize
  assert len(saved.planner.action.mean) == 3
  assert all(s > 0 for s in saved.planner.action.std)
  # The last step's EMA update, with its warmed-up decay (0.31 at step 3,
  # below the tiny config's ema_decay 0.5).
  decay = float(trainer.ema_decay_at(train_config, steps - 1))
  assert decay == pytest.approx(4 / 13)
  jax.tree.map(lambda e, p, r: np.testing.assert_allclose(
      e, decay * p + (1 - decay) * r, rtol=1e-5, atol=1e-7),
               ema, previous_ema, raw)
