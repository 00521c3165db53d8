"""`config_files.load`: package configs by name, anything else by path."""

import pathlib

import pytest

from cplanner_jax import config_files
from cplanner_jax.configs import evaluate, suite, tokenizer

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_names_are_the_package_modules_with_a_get_config():
  package_files = {f.stem for f in (ROOT / 'cplanner_jax' / 'configs')
                   .glob('*.py') if f.stem != '__init__'}
  configs = {stem for stem in package_files
             if 'def get_config(' in (ROOT / 'cplanner_jax' / 'configs' /
                                      f'{stem}.py').read_text()}
  assert set(config_files.names()) == configs
  assert {'evaluate', 'suite', 'tokenizer'} <= configs
  # Every module there is a config: the method registry sits in the
  # bottom layer (`cplanner_jax/methods.py`), so no config import pulls it.
  assert configs == package_files and 'methods' not in configs
  # Every repository config file has its defaults in the package.
  assert {f.stem for f in (ROOT / 'configs').glob('*.py')} <= configs


@pytest.mark.parametrize('module', [evaluate, suite, tokenizer])
def test_bare_names_and_repository_files_agree(module, monkeypatch):
  monkeypatch.chdir(ROOT)  # for the relative path
  name = module.__name__.rsplit('.', 1)[-1]
  expected = module.get_config().to_dict()
  for spec in (name, f'{name}.py', ROOT / 'configs' / f'{name}.py',
               f'configs/{name}.py'):
    assert config_files.load(spec).to_dict() == expected, spec


def test_a_user_file_takes_arguments(tmp_path, monkeypatch):
  path = tmp_path / 'mine.py'
  path.write_text(
      'from cplanner_jax.configs.suite import get_config as _suite\n'
      'def get_config(version="9.9"):\n'
      '  config = _suite()\n'
      '  config.version = version\n'
      '  return config\n')
  assert config_files.load(path).version == '9.9'
  assert config_files.load(str(path), '2.0').version == '2.0'
  # A bare name that is no package config is a file in the working folder.
  monkeypatch.chdir(tmp_path)
  assert config_files.load('mine.py').version == '9.9'


def test_errors_name_the_config(tmp_path):
  with pytest.raises(FileNotFoundError,
                     match=r"'nope'.*\[.*'evaluate', .*'suite', .*'tokenizer'"):
    config_files.load('nope')
  with pytest.raises(FileNotFoundError, match='missing.py'):
    config_files.load(tmp_path / 'missing.py')
  empty = tmp_path / 'empty.py'
  empty.write_text('x = 1\n')
  with pytest.raises(ValueError, match='empty.py.*has no get_config'):
    config_files.load(empty)
  with pytest.raises(ValueError, match="unknown layout 'plant'"):
    config_files.load('tokenizer', 'plant')
