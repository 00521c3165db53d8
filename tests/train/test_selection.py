"""Checkpoint selection never reads a split the tables report: the trainer
refuses a selection or training split that is a reported one (by path,
shared file or generator stream), and validation reads its own path."""

import json

import pytest

from cplanner_jax.configs import training
from cplanner_jax.data import reader
from cplanner_jax.train import trainer as trainer_lib
from cplanner_jax.train import validation as validation_lib
from tests.train import train_helpers


def _fake_split(directory, split, seed, version='2.2.0'):
  """A generated split's layout (a manifest and a shard file): enough for
  the selection check, which reads no record."""
  directory.mkdir(parents=True)
  (directory / f'{split}.tfrecord-00000-of-00001').write_bytes(b'')
  (directory / 'manifest.json').write_text(json.dumps(
      {'version': version, 'split': split, 'seed': seed}))
  return f'{directory}/{split}.tfrecord*'


def _config(tmp_path, selection, reported):
  config = train_helpers.tiny_config(
      _fake_split(tmp_path / 'train', 'train', 0), str(tmp_path / 'tfds'))
  config.validation.path = selection
  config.validation.reported_paths = tuple(reported)
  return config


def test_the_default_selection_split_is_none_the_tables_report():
  config = training.get_config('consistency', 'small')
  assert config.validation.path == training.SELECTION_PATH
  assert config.validation.num_scenarios >= 200
  assert config.validation.path not in config.validation.reported_paths
  # Among the reported: the reproduction table's split.
  from cplanner_jax.configs import reproduce  # pylint: disable=g-import-not-at-top
  assert reproduce.get_config().data.path in config.validation.reported_paths


def test_selecting_on_the_reported_path_is_refused(tmp_path):
  reported = _fake_split(tmp_path / 'validation_500', 'validation', 0)
  config = _config(tmp_path, reported, [reported])
  with pytest.raises(ValueError, match='config.validation.path.*the same path'):
    trainer_lib.check_config(config)


def test_another_folder_of_the_same_stream_is_refused(tmp_path):
  """A split regenerated elsewhere with the reported split's seed holds
  the same scenarios (scenario i depends on version, split, seed, i)."""
  reported = _fake_split(tmp_path / 'validation_500', 'validation', 0)
  copy = _fake_split(tmp_path / 'my_selection', 'validation', 0)
  config = _config(tmp_path, copy, [reported])
  with pytest.raises(ValueError, match="same generated stream.*seed 0"):
    trainer_lib.check_config(config)


def test_training_on_a_reported_split_is_refused(tmp_path):
  reported = _fake_split(tmp_path / 'validation_500', 'validation', 0)
  selection = _fake_split(tmp_path / 'selection', 'validation', 100)
  config = _config(tmp_path, selection, [reported])
  config.data.train_path = reported
  with pytest.raises(ValueError, match='config.data.train_path'):
    trainer_lib.check_config(config)


def test_another_seed_is_accepted_and_is_the_split_read(tmp_path,
                                                        monkeypatch):
  reported = _fake_split(tmp_path / 'validation_500', 'validation', 0)
  other_version = _fake_split(tmp_path / 'old', 'validation', 100, '2.1.0')
  selection = _fake_split(tmp_path / 'selection', 'validation', 100)
  config = _config(tmp_path, selection, [reported, other_version])
  trainer_lib.check_config(config)  # no error
  read = []

  def fake_read(spec, **kwargs):
    del kwargs
    read.append(spec)
    return iter(())

  monkeypatch.setattr(reader, 'read_scenarios', fake_read)
  trainer = trainer_lib.Trainer(config, tmp_path / 'workdir')
  with pytest.raises(FileNotFoundError, match='config.validation.path'):
    trainer.make_validation()
  assert read == [selection]


def test_a_config_from_before_the_check_is_not_refused(tmp_path):
  """An older config.json has no reported_paths: nothing to check."""
  reported = _fake_split(tmp_path / 'validation', 'validation', 0)
  config = _config(tmp_path, reported, [])
  del config.validation['reported_paths']
  trainer_lib.check_config(config)


def test_a_config_from_before_the_recipe_keeps_its_samples():
  """A config.json written before aggregation, the correction and the
  reported splits (fields absent, perturbation off as it then was) reads as
  log replay with no aggregation, and is not refused."""
  import ml_collections  # pylint: disable=g-import-not-at-top
  from cplanner_jax.configs import demo  # pylint: disable=g-import-not-at-top
  legacy = demo.get_config().to_dict()
  for field in ('aggregation', 'correction_steps'):
    del legacy['data'][field]
  del legacy['data']['perturbation']['drift_steps']
  del legacy['validation']['reported_paths']
  legacy['data']['perturbation']['probability'] = 0.0
  config = ml_collections.ConfigDict(legacy)
  samples = train_helpers.sample_config(config)
  assert samples.perturbation.probability == 0.0
  assert samples.aggregation.frames == 0
  validation_lib.check_selection(config)


@pytest.mark.parametrize('name', ['demo', 'demo_mlp'])
def test_the_committed_checkpoints_were_trained_by_the_recipe(name):
  """Perturbed starts and aggregation on, selected on the held-out split,
  never on a reported one."""
  import pathlib  # pylint: disable=g-import-not-at-top
  import ml_collections  # pylint: disable=g-import-not-at-top
  root = pathlib.Path(__file__).resolve().parents[2]
  config = ml_collections.ConfigDict(json.loads(
      (root / 'checkpoints' / name / 'config.json').read_text()))
  samples = train_helpers.sample_config(config)
  assert samples.perturbation.probability > 0
  assert samples.aggregation.frames > 0
  assert config.validation.path == training.SELECTION_PATH
  validation_lib.check_selection(config)


@pytest.mark.parametrize('kind', ['consistency', 'diffusion', 'mlp', 'plant'])
def test_demo_and_cpu_budgets_share_the_recipes_data(kind):
  """Both budgets: several thousand training scenarios, batches of at
  least 64 scenarios, perturbed starts and aggregation on, selection on
  the held-out split; the CPU budget runs longer than the demo."""
  from cplanner_jax.configs import cpu, demo  # pylint: disable=g-import-not-at-top
  demo_config, cpu_config = demo.get_config(kind), cpu.get_config(kind)
  for config in (demo_config, cpu_config):
    assert config.planner.kind == kind
    assert config.data.train_path == demo.TRAIN_PATH
    assert demo.TRAIN_SCENARIOS >= 2000
    assert config.batch_size >= 64
    assert config.data.perturbation.probability > 0
    assert train_helpers.sample_config(config).aggregation.frames > 0
    assert config.validation.path == training.SELECTION_PATH
    assert config.validation.num_scenarios >= 200
    assert config.num_train_steps % config.eval_every == 0
  assert cpu_config.num_train_steps > demo_config.num_train_steps
