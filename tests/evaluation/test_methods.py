"""The method registry (`methods.py`) is the one list of names: the
planner kinds, the evaluator's policies and the seed-independent methods
all come from it, and a name outside it is refused naming its field."""

import json

import pytest

from cplanner_jax import demo
from cplanner_jax import evaluation
from cplanner_jax import methods
from cplanner_jax.configs import planner as planner_config
from cplanner_jax.configs import reproduce as reproduce_config
from cplanner_jax.configs import training
from cplanner_jax.evaluation import outputs
from cplanner_jax.evaluation import reproduce
from cplanner_jax.models import actions as actions_lib
from cplanner_jax.models import planner as planner_lib
from cplanner_jax.sim import dynamics


def test_the_kind_lists_are_the_registrys():
  assert planner_config.KINDS is methods.KINDS
  assert planner_lib.KINDS is methods.KINDS
  assert planner_lib.GENERATIVE_KINDS is methods.GENERATIVE_KINDS
  assert planner_lib.REGRESSION_KINDS is methods.REGRESSION_KINDS
  assert set(methods.KINDS) == (set(methods.GENERATIVE_KINDS) |
                                set(methods.REGRESSION_KINDS))
  assert set(methods.POLICIES) == (set(methods.KINDS) |
                                   set(methods.REFERENCE_POLICIES))
  # The generative methods sample: their rows depend on the seed.
  assert set(methods.DETERMINISTIC) == (set(methods.POLICIES) -
                                        set(methods.GENERATIVE_KINDS))


@pytest.mark.parametrize('name', methods.POLICIES)
def test_every_method_has_its_policy_or_its_training_config(name):
  method = methods.METHODS[name]
  if method.learned:
    # A learned method's name is the planner kind it trains and loads.
    assert training.get_config(name, 'tiny').planner.kind == name
    assert method.default_steps >= 1
    # What it compands is a dimension of the action space.
    assert set(method.compand) <= set(actions_lib.NAMES)
  else:
    assert not method.compand
    assert callable(evaluation.reference_policy(name, dynamics.DeltaLocal()))


def test_an_alias_is_its_method_and_an_unknown_name_names_the_field():
  assert methods.canonical_name('mlp_decoder') == 'mlp'
  assert methods.get('mlp_decoder') is methods.METHODS['mlp']
  for name in methods.POLICIES:
    assert methods.canonical_name(name) == name
  with pytest.raises(ValueError, match=r"config\.policy\.name='nope'"):
    methods.canonical_name('nope')
  with pytest.raises(ValueError, match=r"config\.methods\.x\.policy='nope'"):
    methods.get('nope', 'config.methods.x.policy')
  with pytest.raises(ValueError, match='family'):
    methods.Method('x', 'neither')


def test_the_shipped_configs_name_registry_methods():
  config = reproduce_config.get_config()
  for name in config.table:
    assert config.methods[name].policy in methods.POLICIES, name
  for _, policy, _, _ in demo.RUNS:
    assert policy in methods.POLICIES


def test_a_reproduce_method_of_an_unknown_policy_is_refused_before_running(
    tmp_path):
  config = reproduce_config.get_config()
  config.output_dir = str(tmp_path)
  config.table = ('expert', 'bad')
  config.methods.bad = reproduce_config._method('nope')  # pylint: disable=protected-access

  def never(eval_config):
    raise AssertionError(f'evaluated {eval_config.policy.name}')

  with pytest.raises(ValueError, match=r"config\.methods\.bad\.policy='nope'"):
    reproduce.run(config, evaluate=never)


def test_a_run_written_under_an_alias_resumes_under_its_method(tmp_path):
  """Rows an 'mlp_decoder' run wrote are the 'mlp' run's: renaming the
  policy does not throw them away; another policy's are not resumed."""
  fingerprint = {'policy': {'name': 'mlp_decoder', 'label': 'x'}, 'seed': 0}
  (tmp_path / outputs.RUN_FILE).write_text(json.dumps(fingerprint))
  (tmp_path / outputs.ROWS_FILE).write_text('{"index": 0}\n')
  same = dict(fingerprint, policy={'name': 'mlp', 'label': 'x'})
  other = dict(fingerprint, policy={'name': 'plant', 'label': 'x'})
  assert outputs.resumable_rows(tmp_path, same) == [{'index': 0}]
  assert outputs.resumable_rows(tmp_path, other) == []
