"""A trained workdir: loaded as a planner, evaluated in closed loop."""

import json

import jax
import numpy as np
import orbax.checkpoint as ocp
import pytest

from cplanner_jax import evaluation
from cplanner_jax import planning, tokenize
from cplanner_jax.configs import evaluate as evaluate_config
from cplanner_jax.data import reader
from cplanner_jax.planning import checkpoint as checkpoints
from cplanner_jax.sim import env
from cplanner_jax.sim.config import sim_config_from
from cplanner_jax.train import trainer
from tests.train import train_helpers


@pytest.fixture(scope='module')
def trained_workdir(train_split, tmp_path_factory):
  """A workdir of the tiny default config, trained in this process."""
  config = train_helpers.tiny_config(
      train_split, str(tmp_path_factory.getbasetemp() / 'tfds'))
  workdir = tmp_path_factory.mktemp('trained')
  trainer.train(config, workdir)
  return workdir


def _saved_state(workdir, step: int) -> dict:
  """The whole `TrainState` the trainer saved at `step` (plain dicts), read
  with orbax directly rather than through `load_planner`."""
  mngr = checkpoints.manager(workdir / checkpoints.CHECKPOINTS, max_to_keep=10,
                             items=('state',), read_only=True)
  return mngr.restore(step, args=ocp.args.Composite(
      state=ocp.args.StandardRestore()))['state']


def _leaves(tree) -> list[np.ndarray]:
  return [np.asarray(a) for a in jax.tree.leaves(checkpoints.as_dict(tree))]


def _max_difference(a, b) -> float:
  assert jax.tree.structure(checkpoints.as_dict(a)) == jax.tree.structure(
      checkpoints.as_dict(b))
  return max(float(np.abs(x - y).max()) for x, y in zip(_leaves(a),
                                                       _leaves(b)))


def test_a_trained_workdir_loads_as_a_planner(train_config, trained_workdir):
  planner, params, config = checkpoints.load_planner(trained_workdir)
  assert planner.kind == 'consistency'
  assert config.num_train_steps == train_config.num_train_steps
  init = trainer.Trainer(train_config, trained_workdir).init_state()
  assert jax.tree.structure(params) == jax.tree.structure(
      checkpoints.as_dict(init.params))
  # The values are the trainer's final EMA weights: not the initial ones,
  # not an earlier checkpoint's, not the raw (non-EMA) parameters.
  final = _saved_state(trained_workdir, train_config.num_train_steps)
  assert int(final['step']) == train_config.num_train_steps
  assert _max_difference(params, final['ema_params']) == 0.0
  earlier = _saved_state(trained_workdir, train_config.checkpoint_every)
  assert int(earlier['step']) == train_config.checkpoint_every
  for other in (init.ema_params, earlier['ema_params'], final['params']):
    assert _max_difference(params, other) > 1e-4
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
  config.save_trajectories = True
  summary = evaluation.evaluate(config)
  assert summary['num_scenarios'] == 2
  assert all(np.isfinite(summary['all'][k]) for k in ('OR', 'CR', 'PR'))
  # Its first plan in scene 0 is the one-step policy's with the trainer's
  # final EMA weights, on that scene's tokens and the evaluator's key.
  ema = _saved_state(workdir, train_config.num_train_steps)['ema_params']
  planner, _, train = checkpoints.load_planner(workdir)
  tokenizer = tokenize.TokenizerConfig.from_config(train.tokenizer)
  policy = planning.make_policy(planner, checkpoints.generative_config(train))
  scenario = next(iter(reader.read_scenarios(config.data.path)))
  sim_config = sim_config_from(config.sim.to_dict())
  observation = tokenize.tokenize(env.reset(scenario, sim_config),
                                  tokenize.build_static(scenario, tokenizer),
                                  tokenizer)
  key = jax.random.split(jax.random.fold_in(
      jax.random.PRNGKey(config.seed), 0), sim_config.num_steps)[0]
  expected = jax.jit(policy)(ema, observation, key).info['plan']
  scenario_id = json.loads((tmp_path / 'eval' / 'per_scenario.jsonl')
                           .read_text().splitlines()[0])['scenario_id']
  saved = np.load(tmp_path / 'eval' / 'trajectories' / f'{scenario_id}.npz')
  np.testing.assert_allclose(saved['plans_plan'][0], expected, rtol=1e-4,
                             atol=1e-4)
  config.save_trajectories = False
  config.policy.name = 'mlp_decoder'
  with pytest.raises(evaluation.CheckpointError,
                     match=r"policy.checkpoint=.*'consistency' planner"):
    evaluation.evaluate(config)
  config.policy.checkpoint = str(tmp_path / 'nothing')
  with pytest.raises(FileNotFoundError,
                     match=r"config.policy.checkpoint='.*nothing'"):
    evaluation.evaluate(config)
