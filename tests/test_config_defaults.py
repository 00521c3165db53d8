"""Every default has one owner: the frozen dataclass of its layer.

The `ml_collections` configs of `cplanner_jax/configs/` are built from those
dataclasses (`config_files.config_dict_from`), never by typing a number
again; the layers below `configs` (every library layer) do not read a
`get_config()`; and each dataclass survives its trip through a ConfigDict
(docs/development.md, "Configuration: who owns what").
"""

import ast
import dataclasses
import io
import json
import pathlib
import subprocess
import sys
import types
import tokenize as tokenize_module

import ml_collections
import pytest

from cplanner_jax import config_files
from cplanner_jax import generative
from cplanner_jax import methods
from cplanner_jax import planning
from cplanner_jax.configs import evaluate as evaluate_config
from cplanner_jax.configs import generative as generative_config
from cplanner_jax.configs import planner as planner_config
from cplanner_jax.configs import suite as suite_config
from cplanner_jax.configs import tokenizer as tokenizer_config
from cplanner_jax.configs import training
from cplanner_jax.data import datatypes
from cplanner_jax.models import actions as actions_lib
from cplanner_jax.sim import config as sim_config
from cplanner_jax.tokenize import TokenizerConfig
from cplanner_jax.train import samples as samples_lib
from cplanner_jax.train import trainer as trainer_lib
from tests.train import train_helpers

ROOT = pathlib.Path(__file__).resolve().parents[1]
CONFIG_SOURCES = sorted((ROOT / 'cplanner_jax' / 'configs').glob('*.py'))

# A config section (the attribute a field is assigned under) -> the
# dataclasses that own its fields' defaults.
SECTION_OWNERS = {
    'data': (datatypes.PaddingConfig, samples_lib.SampleConfig),
    'perturbation': (samples_lib.PerturbationConfig,),
    'aggregation': (samples_lib.AggregationConfig,),
    'policy': (planning.PolicyConfig,),
    'action': (actions_lib.ActionSpace,),
    'sim': (sim_config.SimConfig,),
    'tokenizer': (TokenizerConfig,),
    'schedule': (generative.KarrasSchedule,),
    'recon': (generative.ReconConfig,),
    'ict': (generative.ICTConfig,),
    'distill': (generative.DistillConfig,),
    'edm': (generative.EDMConfig,),
    'dpm_solver': (generative.DPMSolverConfig,),
}
# Modules whose top-level fields are a dataclass's.
MODULE_OWNERS = {
    'suite': (datatypes.PaddingConfig,),
    'tokenizer': (TokenizerConfig,),
    'generative': (generative.ConsistencyConfig,),
}
PADDING_LITERALS = {128, 20_000}
# Lines of cplanner_jax/configs/ where those numbers are something else.
NOT_PADDING = {
    ('suite', "'train': 20_000, 'validation': 2_000, 'test': 2_000})"),
    ('planner', 'config.encoder.update(num_layers=2, width=64, num_heads=4, '
     'ffn_width=128)'),
}


def _defaults(owner):
  """Field -> default of dataclass `owner`, plus the fields a config writes
  in another shape (`ActionSpace`'s low and high as `ranges`)."""
  defaults = {f.name: f.default for f in dataclasses.fields(owner)}
  if owner is actions_lib.ActionSpace:
    defaults['ranges'] = {name: (low, high) for name, low, high in zip(
        actions_lib.NAMES, defaults['low'], defaults['high'])}
  return defaults


def _literal(node):
  """The value of a literal (`ConfigDict(<literal>)` too), else None."""
  if (isinstance(node, ast.Call) and len(node.args) == 1 and
      not node.keywords and (getattr(node.func, 'attr', None) or getattr(
          node.func, 'id', None)) == 'ConfigDict'):
    node = node.args[0]
  try:
    return ast.literal_eval(node)
  except (ValueError, TypeError):
    return None


def _attribute_path(node):
  """`config.a.b` -> ['a', 'b'] (None for anything else)."""
  path = []
  while isinstance(node, ast.Attribute):
    path.append(node.attr)
    node = node.value
  return path[::-1] if isinstance(node, ast.Name) else None


def _retyped_defaults(path: pathlib.Path):
  """Assignments in `path` of a literal equal to its owner's default."""
  found = []
  for node in ast.walk(ast.parse(path.read_text(), str(path))):
    if not isinstance(node, ast.Assign):
      continue
    value = _literal(node.value)
    if value is None:
      continue
    for target in node.targets:
      fields = _attribute_path(target)
      if not fields:
        continue
      if len(fields) == 1:
        owners = MODULE_OWNERS.get(path.stem, ())
      else:
        owners = SECTION_OWNERS.get(fields[-2], ())
      for owner in owners:
        defaults = _defaults(owner)
        if fields[-1] in defaults and value == defaults[fields[-1]]:
          found.append(f'{path.name}:{node.lineno}: {".".join(fields)} = '
                       f'{value!r} re-types {owner.__name__}.{fields[-1]}')
  return found


def test_the_scan_finds_a_retyped_default(tmp_path):
  # The check of the next test, on a file that copies two defaults.
  copy = tmp_path / 'training.py'
  copy.write_text('def get_config():\n'
                  '  config.data.max_num_objects = 128\n'
                  '  config.sim.num_steps = 80\n'
                  '  config.sim.agents = "log"\n'  # a variant: no copy
                  '  config.data.frame_range = (10, 89)\n'
                  '  config.data.perturbation.max_yaw = 0.15\n'
                  '  config.data.perturbation.probability = 0.5\n'  # variant
                  '  config.data.aggregation.params = "ema"\n'
                  '  config.policy.num_candidates = 1\n'
                  '  config.action.ranges = ml_collections.ConfigDict({\n'
                  '      "dx": (-0.14, 6.0), "dy": (-0.35, 0.35),\n'
                  '      "dyaw": (-0.15, 0.15)})\n'
                  '  config.action.horizon = 1\n')
  assert [line.split(':')[1] for line in _retyped_defaults(copy)] == [
      '2', '3', '5', '6', '8', '9', '10', '13']


@pytest.mark.parametrize('path', CONFIG_SOURCES, ids=lambda p: p.stem)
def test_no_config_module_retypes_a_dataclass_default(path):
  assert _retyped_defaults(path) == []


@pytest.mark.parametrize('path', CONFIG_SOURCES, ids=lambda p: p.stem)
def test_no_config_module_writes_the_womd_padding(path):
  numbers = []
  for token in tokenize_module.generate_tokens(
      io.StringIO(path.read_text()).readline):
    if token.type == tokenize_module.NUMBER and (
        int(float(token.string.replace('_', ''))) in PADDING_LITERALS
        and (path.stem, token.line.strip()) not in NOT_PADDING):
      numbers.append(f'{path.name}:{token.start[0]}: {token.line.strip()}')
  assert numbers == [], 'the padding is datatypes.PaddingConfig\'s'


def _padding_fields(section):
  padding = dataclasses.asdict(datatypes.PaddingConfig())
  return {k: section[k] for k in padding if k in section}, padding


@pytest.mark.parametrize('kind', methods.KINDS)
@pytest.mark.parametrize('size', planner_config.SIZES)
def test_built_configs_hold_the_owners_defaults(kind, size):
  config = training.get_config(kind, size)
  used, padding = _padding_fields(config.data)
  assert used and used == {k: padding[k] for k in used}
  assert config.tokenizer.to_dict() == dataclasses.asdict(TokenizerConfig())
  assert config.generative.to_dict() == generative.to_dict(
      generative.GenerativeConfig())
  protocol = dataclasses.asdict(sim_config.PROTOCOL)
  del protocol['idm']  # not a field of the command line's config
  assert config.validation.sim.to_dict() == protocol
  assert config.policy.steps == methods.get(kind).default_steps
  assert config.policy.num_candidates == planning.PolicyConfig().num_candidates
  assert config.policy.max_accel == planning.PolicyConfig().max_accel
  # The samples the trainer draws: SampleConfig's defaults, perturbation
  # and aggregation on.
  # The action space's defaults, with the method's own companding.
  space = dataclasses.replace(actions_lib.ActionSpace(),
                              compand=methods.get(kind).compand)
  assert actions_lib.ActionSpace.from_config(config.planner.action) == space
  assert train_helpers.sample_config(config) == samples_lib.SampleConfig(
      action_space=space,
      perturbation=samples_lib.PerturbationConfig(probability=0.5),
      aggregation=samples_lib.AggregationConfig(frames=1))


def test_evaluation_suite_and_tokenizer_configs_hold_the_owners_defaults():
  evaluation = evaluate_config.get_config()
  protocol = dataclasses.asdict(sim_config.PROTOCOL)
  del protocol['idm']
  assert evaluation.sim.to_dict() == protocol
  assert evaluation.policy.num_candidates == (
      planning.PolicyConfig().num_candidates)
  assert evaluation.policy.max_accel == planning.PolicyConfig().max_accel
  used, padding = _padding_fields(evaluation.data)
  assert used and used == {k: padding[k] for k in used}
  used, padding = _padding_fields(suite_config.get_config())
  assert set(used) == {'max_num_objects', 'max_num_roadgraph_points',
                       'num_traffic_lights'}
  assert used == {k: padding[k] for k in used}
  for layout in ('default', 'latentdriver'):
    assert tokenizer_config.get_config(layout).to_dict() == (
        dataclasses.asdict(TokenizerConfig.for_layout(layout)))


def test_below_configs_nothing_reads_a_config_module():
  # Importing the layers under `configs` loads none of its modules (so no
  # `get_config()` runs at import: the dataclasses own the defaults).
  code = ('import sys\n'
          'import cplanner_jax.methods, cplanner_jax.data, cplanner_jax.sim'
          ', cplanner_jax.scenarios, cplanner_jax.tokenize'
          ', cplanner_jax.generative, cplanner_jax.models'
          ', cplanner_jax.planning, cplanner_jax.evaluation'
          ', cplanner_jax.train, cplanner_jax.visualize\n'
          'print(sorted(m for m in sys.modules\n'
          '             if m.startswith("cplanner_jax.configs")))\n')
  assert _printed_by(code) == '[]'


def test_importing_the_configs_loads_no_training_machinery():
  # A config is read by every command (and by `config_files.load`): it
  # must not pull in the trainer's dataset and checkpoint libraries.
  # TensorFlow is not installed here, so TFDS, grain and orbax (which the
  # trainer imports) are what an eager import would show.
  code = ('import sys\n'
          'import cplanner_jax.configs.training\n'
          'heavy = {"tensorflow", "tensorflow_datasets", "grain", "orbax"}\n'
          'print(sorted(heavy & {m.split(".")[0] for m in sys.modules}))\n')
  assert _printed_by(code) == '[]'


def _printed_by(code: str) -> str:
  """What `code` prints in a fresh interpreter (imports start clean)."""
  out = subprocess.run([sys.executable, '-c', code], check=True,
                       capture_output=True, text=True, cwd=ROOT)
  return out.stdout.strip()


@pytest.mark.parametrize('config', [
    sim_config.PROTOCOL,
    sim_config.SimConfig(environment='waymax', agents='log',
                         invalidate_on_end=True, allow_new_objects=False,
                         num_steps=40,
                         idm=sim_config.IDMConfig(desired_vel=20.0)),
], ids=['protocol', 'edited'])
def test_sim_config_round_trips(config):
  built = config_files.config_dict_from(config)
  assert sim_config.sim_config_from(built) == config


@pytest.mark.parametrize('config', [
    TokenizerConfig(), TokenizerConfig.for_layout('latentdriver'),
    TokenizerConfig(num_neighbours=63, rdp_epsilon=1.0)],
    ids=['default', 'latentdriver', 'edited'])
def test_tokenizer_config_round_trips(config):
  assert TokenizerConfig.from_config(
      config_files.config_dict_from(config)) == config


def test_generative_config_round_trips():
  assert generative.from_config(generative_config.get_config()) == (
      generative.GenerativeConfig())
  edited = generative.GenerativeConfig(
      consistency=generative.ConsistencyConfig(
          loss='ict', ict=generative.ICTConfig(total_steps=1000),
          schedule=generative.KarrasSchedule(eps=0.001)),
      dpm_solver=generative.DPMSolverConfig(grid='karras', num_steps=4))
  config = ml_collections.ConfigDict(generative.to_dict(edited))
  assert generative.from_config(config) == edited


@pytest.mark.parametrize('config', [
    datatypes.PaddingConfig(),
    datatypes.PaddingConfig(max_num_objects=8, max_num_roadgraph_points=500,
                            roadgraph_keep_radius=40.0)],
    ids=['womd', 'small'])
def test_padding_round_trips(config):
  built = config_files.config_dict_from(config)
  assert datatypes.PaddingConfig.from_section(built) == config
  # A section holding padding among other fields (the configs' `data`).
  built.path = 'x.tfrecord'
  assert datatypes.PaddingConfig.from_section(built) == config


@pytest.mark.parametrize('config', [
    samples_lib.SampleConfig(
        perturbation=samples_lib.PerturbationConfig(probability=0.5),
        aggregation=samples_lib.AggregationConfig(frames=1)),
    samples_lib.SampleConfig(
        frames_per_scenario=4, frame_range=(12, 80), correction_steps=3,
        perturbation=samples_lib.PerturbationConfig(
            probability=0.25, max_lateral=2.0, max_yaw=0.3, drift_steps=7),
        aggregation=samples_lib.AggregationConfig(
            frames=2, rollout_steps=6, params='current'),
        action_space=actions_lib.ActionSpace(horizon=3))],
    ids=['training', 'edited'])
def test_sample_config_round_trips(config):
  # Built as configs/training.py builds `data`, read back by the trainer.
  built = training.get_config('consistency', 'tiny')
  built.data.frames_per_scenario = config.frames_per_scenario
  built.data.frame_range = config.frame_range
  built.data.correction_steps = config.correction_steps
  built.data.perturbation = config_files.config_dict_from(config.perturbation)
  built.data.aggregation = config_files.config_dict_from(config.aggregation)
  built.planner.action = planner_config.action_config(config.action_space)
  assert train_helpers.sample_config(built) == config


@pytest.mark.parametrize('space', [
    actions_lib.ActionSpace(),
    actions_lib.ActionSpace(horizon=4, low=(-1.0, -0.5, -0.2),
                            high=(8.0, 0.5, 0.2), mean=(0.1, 0.0, 0.0),
                            std=(0.2, 0.01, 0.02))],
    ids=['default', 'standardized'])
def test_action_space_round_trips(space):
  built = planner_config.action_config(space)
  assert actions_lib.ActionSpace.from_config(built) == space
  # Through a checkpoint's config.json (the way planning/checkpoint.py
  # reads it: tuples come back as lists).
  again = ml_collections.ConfigDict(json.loads(built.to_json_best_effort()))
  assert actions_lib.ActionSpace.from_config(again) == space


@pytest.mark.parametrize('config', [
    planning.PolicyConfig(), planning.PolicyConfig(steps=4, num_candidates=8)],
    ids=['default', 'edited'])
def test_policy_config_round_trips(config):
  # The fields `config.policy` exposes, read back as the trainer reads them.
  built = training.get_config('consistency', 'tiny')
  built.policy.steps = config.steps
  built.policy.num_candidates = config.num_candidates
  trainer = types.SimpleNamespace(config=built)
  assert trainer_lib.Trainer.policy_config(trainer) == config


def test_config_dict_from_keeps_the_types():
  built = config_files.config_dict_from(sim_config.PROTOCOL, omit=('idm',))
  assert 'idm' not in built
  # A None field is a placeholder of its type: an override must be a bool.
  assert built.invalidate_on_end is None
  built.invalidate_on_end = True
  with pytest.raises(TypeError):
    built.allow_new_objects = 'yes'
  ict = config_files.config_dict_from(generative.ICTConfig())
  ict.total_steps = 5
  with pytest.raises(TypeError):
    ict.total_steps = 'many'
  with pytest.raises(TypeError, match='dataclass instance'):
    config_files.config_dict_from(sim_config.SimConfig)


def test_library_code_takes_the_tokenizer_dataclass_only():
  # A ConfigDict is converted once, at the entry point; below it a mapping
  # is a mistake, named, not converted again.
  from cplanner_jax import tokenize  # pylint: disable=g-import-not-at-top
  config = tokenizer_config.get_config()
  with pytest.raises(TypeError, match='build_static: expected a '
                     'TokenizerConfig, got ConfigDict'):
    tokenize.build_static(None, config)
  with pytest.raises(TypeError, match='raw_tokens: expected a '
                     'TokenizerConfig, got dict'):
    tokenize.raw_tokens(None, config.to_dict())
  assert tokenize.TokenizerConfig.from_config(config) == TokenizerConfig()
