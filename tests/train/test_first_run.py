"""A fresh clone trains: the default data is generated on first use, other
missing data and a damaged checkpoint stop with what to do."""

import pytest

from cplanner_jax import sharding
from cplanner_jax.configs import training
from cplanner_jax.data import reader
from cplanner_jax.planning import checkpoint
from cplanner_jax.scenarios import generate
from cplanner_jax.train import first_run
from cplanner_jax.train import trainer
from tests.train import train_helpers


def _fresh_clone_config():
  """The tiny config reading the suite's default locations, which a fresh
  clone does not have, with a tiny `data.suite` to generate there."""
  config = train_helpers.tiny_config(training.suite_split_path('train'),
                                     'data_cache/tfds')
  config.validation.path = training.SELECTION_PATH
  config.data.suite.train_scenarios = 4
  config.data.suite.validation_scenarios = 2
  config.data.suite.seed = 4
  config.data.suite.validation_seed = 5
  config.data.suite.workers = 1
  config.num_train_steps = 2
  config.checkpoint_every = 2
  config.eval_every = 2
  return config


def test_the_default_locations_are_generated_when_empty(tmp_path,
                                                        monkeypatch, capsys):
  monkeypatch.chdir(tmp_path)
  config = _fresh_clone_config()
  first_run.ensure_data(config)
  out = capsys.readouterr().out
  assert ("train: config.data.train_path='data_cache/suite/train/train."
          "tfrecord*' (in the embedded suite's directory) matches no "
          'file: generating that split there (config.data.suite.'
          'train_scenarios=4, config.data.suite.seed=4)') in out
  assert ("config.data.suite.validation_scenarios=2, "
          "config.data.suite.validation_seed=5)") in out
  assert 'generating 4 train scenarios into data_cache/suite/train' in out
  assert 'generating 2 validation scenarios into' in out
  version = generate.load_config().version
  for split, name, size, seed in (('train', 'train', 4, 4),
                                  ('validation', 'selection', 2, 5)):
    directory = tmp_path / 'data_cache' / 'suite' / name
    assert generate._holds_split(directory, split, size, seed, version)
    scenarios = reader.read_all(training.suite_split_path(split, name))
    assert len(scenarios) == size
  # Present data is read as it is, never regenerated.
  stamps = reader.spec_stamps(training.suite_split_path('train'))
  first_run.ensure_data(config)
  assert 'generating' not in capsys.readouterr().out
  assert reader.spec_stamps(training.suite_split_path('train')) == stamps


def test_another_missing_path_names_the_field_and_the_command(tmp_path):
  config = _fresh_clone_config()
  config.data.train_path = str(tmp_path / 'mine' / 'train.tfrecord*')
  with pytest.raises(FileNotFoundError) as error:
    first_run.ensure_data(config)
  message = str(error.value)
  assert message.startswith(f"config.data.train_path='{tmp_path}/mine/")
  assert ('python -m cplanner_jax.scenarios.generate --split train '
          f'--num-scenarios 4 --seed 4 --out {tmp_path}/mine') in message
  assert not (tmp_path / 'mine').exists()

  config.data.train_path = training.suite_split_path('train')
  config.validation.path = str(tmp_path / 'val@3')
  with pytest.raises(FileNotFoundError) as error:
    first_run.ensure_data(config)
  message = str(error.value)
  assert message.startswith(f"config.validation.path='{tmp_path}/val@3': ")
  assert '3 of 3 shards missing' in message
  assert ('python -m cplanner_jax.scenarios.generate --split validation '
          '--num-scenarios 2 --seed 5 --out DIR  (then set it to '
          "'DIR/validation.tfrecord*')") in message


@pytest.mark.slow
def test_a_fresh_clone_trains(tmp_path, monkeypatch, capsys):
  monkeypatch.chdir(tmp_path)
  last = trainer.train(_fresh_clone_config(), 'runs/first')
  assert 'generating 4 train scenarios' in capsys.readouterr().out
  assert last['val_OR'] is not None
  assert (tmp_path / 'runs' / 'first' / 'checkpoints' / '2').is_dir()


def test_a_damaged_checkpoint_to_resume_says_what_to_do(train_config,
                                                        tmp_path):
  # A workdir whose only checkpoint has one byte range of its state's tree
  # metadata overwritten (saved from the initial state: training it first
  # would only cost time).
  run = trainer.Trainer(train_config, tmp_path)
  state = sharding.replicate(run.init_state(), run.mesh)
  manager = checkpoint.manager(tmp_path / checkpoint.CHECKPOINTS,
                               max_to_keep=3)
  trainer.save_state(manager, 2, state, {'position': 0})
  manager.wait_until_finished()
  damaged = tmp_path / 'checkpoints' / '2' / 'state' / '_METADATA'
  raw = bytearray(damaged.read_bytes())
  raw[5:25] = b'\xff' * 20
  damaged.write_bytes(bytes(raw))
  with pytest.raises(checkpoint.CheckpointRestoreError) as error:
    trainer.train(train_config, tmp_path)
  message = str(error.value)
  assert f'checkpoint {tmp_path}/checkpoints/2 cannot be restored' in message
  assert f'the file {damaged} is damaged' in message
  assert f'Steps on disk in {tmp_path}/checkpoints: [2]' in message
  assert 'train from scratch in a new --workdir' in message
  assert damaged.read_bytes() == bytes(raw)  # nothing rewritten
