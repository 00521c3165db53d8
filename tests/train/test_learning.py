"""The trainer learns every planner kind, and stops on a NaN loss."""

import jax
import numpy as np
import pytest

from cplanner_jax.models import planner as planner_lib
from cplanner_jax.train import loader as loader_lib
from cplanner_jax.train import losses
from cplanner_jax.train import samples as samples_lib
from cplanner_jax.train import trainer


@pytest.mark.slow
@pytest.mark.parametrize('kind', planner_lib.KINDS)
def test_a_few_steps_lower_the_loss(kind, train_config, tmp_path):
  train_config.planner.kind = kind
  run = trainer.Trainer(train_config, tmp_path)
  builder = trainer.prepare_dataset(train_config)
  batch = run.global_batch(next(loader_lib.make_loader(
      builder, 'train', batch_size=train_config.batch_size, seed=0)))
  # The samples are the same for every kind (one compile, then the
  # persistent cache); so are the noise and times: before and after, only
  # the parameters change.
  samples = jax.jit(samples_lib.make_samples, static_argnums=2)(
      batch, jax.random.PRNGKey(0), run.samples)
  evaluate = jax.jit(lambda params, samples: losses.planner_loss(
      run.planner, run.generative, params, samples, jax.random.PRNGKey(1),
      step=0, deterministic=True)[0])
  state = run.init_state()
  before = float(evaluate(state.params, samples))
  for _ in range(25):
    state, metrics = run.step_fn(state, batch, None)
  after = float(evaluate(state.params, samples))
  assert np.isfinite(before) and np.isfinite(after)
  # Fixed samples, noise and times: a drop is the parameters' doing. EDM's
  # weighted loss keeps a large part it cannot lower (8.5 % drop measured
  # for diffusion after 25 steps), so the bar is 5 %.
  assert after < 0.95 * before, (kind, before, after)


def test_a_nan_loss_stops_the_run_naming_the_step(train_config, tmp_path):
  # A NaN learning rate turns the parameters NaN at step 1, so the loss of
  # step 2 is NaN.
  train_config.optimizer.learning_rate = float('nan')
  with pytest.raises(trainer.TrainingDivergedError,
                     match=r'loss is nan at step 2'):
    trainer.train(train_config, tmp_path)
  # The checkpoints on disk hold no NaN step.
  assert not (tmp_path / 'checkpoints' / '2').exists()
