"""A trained workdir: loaded as a planner, evaluated in closed loop."""

import jax
import numpy as np
import pytest

from cplanner_jax import evaluate as evaluate_lib
from cplanner_jax.configs import evaluate as evaluate_config
from cplanner_jax.planning import checkpoint as checkpoints
from cplanner_jax.train import trainer
from tests.train import train_testlib


@pytest.fixture(scope='module')
def trained_workdir(train_split, tmp_path_factory):
  """A workdir of the tiny default config, trained in this process."""
  config = train_testlib.tiny_config(
      train_split, str(tmp_path_factory.getbasetemp() / 'tfds'))
  workdir = tmp_path_factory.mktemp('trained')
  trainer.train(config, workdir)
  return workdir


def test_a_trained_workdir_loads_as_a_planner(train_config, trained_workdir):
  planner, params, config = checkpoints.load_planner(trained_workdir)
  assert planner.kind == 'consistency'
  assert config.num_train_steps == train_config.num_train_steps
  assert jax.tree.structure(params) == jax.tree.structure(
      checkpoints.as_dict(trainer.Trainer(train_config, trained_workdir)
                          .init_state().params))
  with pytest.raises(FileNotFoundError, match='policy.checkpoint'):
    checkpoints.load_planner(trained_workdir / 'missing',
                             'policy.checkpoint')


def test_the_evaluator_runs_a_trained_workdir(train_config, trained_workdir,
                                              tmp_path):
  workdir = trained_workdir
  config = evaluate_config.get_config()
  config.data.path = train_config.data.train_path
  config.data.max_scenarios = 2
  config.batch_size = 2
  config.progress_bar = False
  config.output_dir = str(tmp_path / 'eval')
  config.policy.name = 'consistency'
  config.policy.checkpoint = str(workdir)
  summary = evaluate_lib.evaluate(config)
  assert summary['num_scenarios'] == 2
  assert all(np.isfinite(summary['all'][k]) for k in ('OR', 'CR', 'PR'))
  config.policy.name = 'mlp_decoder'
  with pytest.raises(evaluate_lib.CheckpointError,
                     match=r"policy.checkpoint=.*'consistency' planner"):
    evaluate_lib.evaluate(config)
  config.policy.checkpoint = str(tmp_path / 'nothing')
  with pytest.raises(FileNotFoundError,
                     match=r"config.policy.checkpoint='.*nothing'"):
    evaluate_lib.evaluate(config)
