"""Every policy name of the evaluator drives full episodes, the learned ones
from tiny checkpoints (perturbed initial weights) written the way the
trainer writes them, their actions those of the policy itself; and the
reproduction table's JSON has every field."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cplanner_jax import evaluation, models, planning, tokenize
from cplanner_jax import methods
from cplanner_jax.configs import evaluate as evaluate_config
from cplanner_jax.configs import reproduce as reproduce_config
from cplanner_jax.configs import training
from cplanner_jax.data import datatypes, reader
from cplanner_jax.evaluation import reproduce
from cplanner_jax.planning import checkpoint
from cplanner_jax.scenarios import generate
from cplanner_jax.sim import env
from cplanner_jax.sim.config import sim_config_from
from cplanner_jax.train import trainer

# policy name (every method of the registry) -> (policy.steps,
# policy.num_candidates, action horizon): the samplers' other settings ride
# along.
CASES = {
    'expert': (None, 1, None),
    'constant_velocity': (None, 1, None),
    'plant': (None, 1, 2),
    'mlp': (None, 1, 1),
    'diffusion': (3, 1, 1),
    'consistency': (2, 4, 3),
}


@pytest.fixture(scope='module')
def records(tmp_path_factory):
  """Two generated scenarios (a cruise and a cut-in) on disk."""
  out = tmp_path_factory.mktemp('scenarios')
  generate.write_split('validation', 2, 0, out, workers=1)
  return f'{out}/validation.tfrecord*'


def _perturb(params, seed: int, scale: float = 0.1):
  """`params` plus Gaussian noise on every leaf: a fresh decoder outputs
  exactly 0, so its plans would not depend on the scene (NumPy noise: eager
  `jax.random` compiles one program per leaf shape)."""
  rng = np.random.default_rng(seed)
  return jax.tree.map(
      lambda leaf: jnp.asarray(
          np.asarray(leaf) + scale * rng.normal(size=leaf.shape),
          leaf.dtype), params)


@pytest.fixture(scope='module')
def learned(tmp_path_factory):
  """{policy name: (workdir, training config, EMA params)} of tiny planners
  with perturbed weights, written the way the trainer writes them."""
  out = {}
  for seed, (name, (_, _, horizon)) in enumerate(CASES.items()):
    if not methods.METHODS[name].learned:
      continue
    config = training.get_config(name, 'tiny')
    config.planner.action.horizon = horizon
    workdir = tmp_path_factory.mktemp(name)
    run = trainer.Trainer(config, workdir)
    state = run.init_state()
    state = state.replace(ema_params=_perturb(state.ema_params, seed))
    checkpoint.save_config(workdir, config)
    manager = checkpoint.manager(workdir / checkpoint.CHECKPOINTS,
                                 max_to_keep=1)
    trainer.save_state(manager, 0, state, loader_state={})
    manager.wait_until_finished()
    out[name] = (str(workdir), config, state.ema_params)
  return out


@pytest.fixture(scope='module')
def checkpoints(learned):
  """{policy name: workdir} of the tiny planners."""
  return {name: workdir for name, (workdir, _, _) in learned.items()}


def _config(tmp_path, records, name, checkpoints):
  steps, num_candidates, _ = CASES[name]
  config = evaluate_config.get_config()
  config.data.path = records
  config.batch_size = 2
  config.progress_bar = False
  config.output_dir = str(tmp_path / name)
  config.policy.name = name
  config.policy.checkpoint = checkpoints.get(name, '')
  config.policy.steps = steps
  config.policy.num_candidates = num_candidates
  return config


def _first_step_plans(config, name, learned, index):
  """`(candidates [K, H, 2], plan [H, 2])` of the first planning step of
  scenario `index`, sampled by the policy itself: the saved parameters (not
  the evaluator's loaded ones), the scene tokenized on its own, the
  sampler's steps and candidates as `config.policy` asks, and the key the
  evaluator documents (`fold_in(seed, index)`, split once per step)."""
  _, train_config, params = learned[name]
  tokenizer = tokenize.TokenizerConfig.from_config(train_config.tokenizer)
  planner = models.make_planner(train_config.planner, tokenizer)
  steps = config.policy.steps or 1
  policy = planning.make_policy(
      planner, checkpoint.generative_config(train_config),
      planning.PolicyConfig(steps=steps,
                            num_candidates=config.policy.num_candidates))
  padding = datatypes.PaddingConfig(
      max_num_objects=config.data.max_num_objects,
      max_num_roadgraph_points=config.data.max_num_roadgraph_points)
  scenario = list(reader.read_scenarios(config.data.path,
                                        padding=padding))[index]
  sim_config = sim_config_from(config.sim.to_dict())
  observation = tokenize.tokenize(env.reset(scenario, sim_config),
                                  tokenize.build_static(scenario, tokenizer),
                                  tokenizer)
  key = jax.random.split(jax.random.fold_in(
      jax.random.PRNGKey(config.seed), index), sim_config.num_steps)[0]
  action = jax.jit(policy)(params, observation, key)
  return np.asarray(action.info['candidates']), np.asarray(
      action.info['plan'])


@pytest.mark.slow
@pytest.mark.parametrize('name', list(CASES))
def test_every_policy_name_drives_full_episodes(name, records, checkpoints,
                                                learned, tmp_path):
  config = _config(tmp_path, records, name, checkpoints)
  config.save_trajectories = True
  summary = evaluation.evaluate(config)
  assert summary['num_scenarios'] == 2 and summary['policy'] == name
  rows = [json.loads(line) for line in
          (tmp_path / name / 'per_scenario.jsonl').read_text().splitlines()]
  for row in rows:
    assert row['steps']['frames'] == list(
        range(datatypes.CURRENT_TIME_INDEX, 91))
    for metric, values in row['steps'].items():
      assert len(values) == 81, metric
      assert all(v is None or np.isfinite(v) for v in values), metric
  assert all(np.isfinite(summary['all'][k]) for k in ('OR', 'CR', 'PR'))
  if name not in learned:
    return
  # The evaluator's first action in each scene is the policy's own sample
  # with the checkpoint's weights on that scene and key: wrong or stale
  # weights, another scene's tokens, or ignored sampler steps or candidate
  # counts all change it.
  first_plans = []
  for row in rows:
    saved = np.load(tmp_path / name / 'trajectories' /
                    f'{row["scenario_id"]}.npz')
    candidates, plan = _first_step_plans(config, name, learned,
                                         row['index'])
    assert saved['plans_candidates'][0].shape == candidates.shape == (
        config.policy.num_candidates, CASES[name][2], 2)
    np.testing.assert_allclose(saved['plans_candidates'][0], candidates,
                               rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(saved['plans_plan'][0], plan, rtol=1e-4,
                               atol=1e-4)
    first_plans.append(plan)
  # The two scenes get different plans (the weights read the scene).
  assert np.abs(first_plans[0] - first_plans[1]).max() > 1e-3


def test_the_reproduction_json_has_every_field(records, checkpoints,
                                               tmp_path):
  config = reproduce_config.get_config()
  config.data.path = records
  config.data.max_scenarios = 2
  config.sim.num_steps = 5
  config.batch_size = 2
  config.seeds = (0, 1)
  config.output_dir = str(tmp_path)
  config.table = ('constant_velocity', 'consistency_1step',
                  'paper_consistency_1step')
  methods = config.methods
  methods.consistency_1step.checkpoint = checkpoints['consistency']
  methods.consistency_1step.training_seeds = ()  # one run
  methods.consistency_1step.num_candidates = 4
  methods.paper_consistency_1step.checkpoint = str(tmp_path / 'absent')
  result = reproduce.run(config)

  written = json.loads((tmp_path / 'reproduce.json').read_text())
  assert written == json.loads(json.dumps(result))
  assert list(written['methods']) == ['constant_velocity', 'consistency_1step',
                                      'paper_consistency_1step']
  absent = written['methods']['paper_consistency_1step']
  assert absent['status'] == 'not run' and 'checkpoint' in absent['reason']
  # Deterministic: one seed; stochastic: every seed.
  assert written['methods']['constant_velocity']['seeds'] == [0]
  learned = written['methods']['consistency_1step']
  assert learned['seeds'] == [0, 1] and learned['num_scenarios'] == 2
  for group in ('all', 'intention_mean'):
    for metric in reproduce.METRICS:
      stats = learned[group][metric]
      assert set(stats) == {'mean', 'std', 'values'}
      assert len(stats['values']) == 2
      assert stats['mean'] == pytest.approx(np.mean(stats['values']))
      # The sample std over seeds (ddof 1), as the table says.
      assert stats['std'] == pytest.approx(np.std(stats['values'], ddof=1))
  # Each seed is its own run: the planner's noise differs, so its SDC
  # drifts from the log differently. (Over these 5 steps the table's
  # metrics can agree to every digit: progress reads route points.)
  divergence = []
  for seed in (0, 1):
    rows = (tmp_path / 'consistency_1step' / f'seed_{seed}' /
            'per_scenario.jsonl').read_text().splitlines()
    divergence.append([json.loads(r)['steps']['log_divergence']
                       for r in rows])
  assert divergence[0] != divergence[1]
  cv = written['methods']['constant_velocity']['all']['PR']
  assert len(cv['values']) == 1 and cv['std'] == 0.0
  table = (tmp_path / 'reproduce.md').read_text()
  assert '| paper_consistency_1step | paper | - | not run' in table
  assert ' ± ' in table


def test_the_reproduction_std_is_the_sample_std_over_seeds():
  """Over these tests' 5-step runs the table's metrics agree between seeds
  (a spread of 0), so the std is checked on summaries with a spread."""
  def summary(value):
    return {group: {k: value for k in reproduce.METRICS}
            for group in ('all', 'intention_mean')}
  stats = reproduce.aggregate([summary(10.0), summary(20.0), summary(60.0)])
  for group in ('all', 'intention_mean'):
    for metric in reproduce.METRICS:
      # mean 30, deviations -20, -10, 30: sqrt(1400 / 2).
      cell = stats[group][metric]
      assert cell['values'] == [10.0, 20.0, 60.0]
      assert cell['mean'] == pytest.approx(30.0)
      assert cell['std'] == pytest.approx(np.sqrt(700.0))
  assert reproduce.aggregate([summary(5.0)])['all']['OR']['std'] == 0.0


@pytest.mark.slow
# imageio-ffmpeg starts ffmpeg by fork/exec, which JAX warns about.
@pytest.mark.filterwarnings('ignore:os.fork')
def test_a_rendered_rollout_reads_back_as_a_video(records, checkpoints,
                                                  tmp_path):
  import imageio.v2 as imageio  # pylint: disable=g-import-not-at-top
  from cplanner_jax.visualize import rollout  # pylint: disable=g-import-not-at-top
  config = _config(tmp_path, records, 'consistency', checkpoints)
  config.save_trajectories = True
  evaluation.evaluate(config)
  saved = dict(np.load(next((tmp_path / 'consistency' / 'trajectories')
                            .glob('*.npz'))))
  # The per-step plans: 80 steps x K 4 candidates x H 3 poses.
  assert saved['plans_candidates'].shape == (80, 4, 3, 2)
  assert saved['plans_plan'].shape == (80, 3, 2)
  result = rollout.render(tmp_path / 'consistency', records,
                          tmp_path / 'video', keep_png=True)
  assert result['frames'] == 81
  video = imageio.mimread(result['video'], memtest=False)
  assert len(video) == 81
  assert video[0].ndim == 3 and video[0].shape[2] == 3
  assert len(list((tmp_path / 'video').glob('*_frames/*.png'))) == 81
  # The scene moves: the first and last frames differ clearly somewhere
  # (the view is fixed, so only boxes, plans and the caption change; a
  # demo rollout measured 1.8 % of pixels changed by more than 40).
  changed = np.abs(video[0].astype(int) - video[-1].astype(int)).max(-1) > 40
  assert changed.mean() > 0.001
  with pytest.raises(FileNotFoundError, match='save_trajectories'):
    rollout.load_rollout(tmp_path / 'nothing')
