"""The family registry: one entry per family, read by the generator, the
suite config and `build`; a config naming an unregistered family is
refused with the file and the field."""

import numpy as np
import pytest

from cplanner_jax.configs import suite as suite_config_lib
from cplanner_jax.scenarios import families, generate, validate

_UNKNOWN_FAMILY = """
from cplanner_jax.configs.suite import get_config as _suite


def get_config():
  config = _suite()
  config.family_weights.flying_cars = 1.0
  return config
"""

_NEGATIVE_WEIGHT = """
from cplanner_jax.configs.suite import get_config as _suite


def get_config():
  config = _suite()
  config.family_weights.cruise = -1.0
  return config
"""


@pytest.mark.parametrize('family', families.REGISTRY, ids=lambda f: f.name)
def test_every_registered_family_builds_a_valid_scenario(family,
                                                         suite_config):
  mode = family.modes[0]
  scene = families.build(family.name, np.random.default_rng(0), mode)
  assert isinstance(scene, families.Scene)
  assert (scene.family, scene.mode) == (family.name, mode)
  assert scene.road_map.conflicts and scene.agents[scene.sdc].role == 'sdc'
  scenario, info = generate.generate_one(family.name, 'validation', 21, 0,
                                         suite_config, mode=mode)
  # A builder whose scenes the validator keeps rejecting is broken, even
  # if a resample gets through.
  assert info['attempts'] <= 5, info
  assert validate.score(scenario).ok
  assert scenario.id == f'gen-va-21-0-{family.code}'
  assert generate.family_of(scenario.id) == family.name


def test_names_and_codes_are_unique_and_every_family_is_multimodal():
  names = [f.name for f in families.REGISTRY]
  codes = [f.code for f in families.REGISTRY]
  assert len(set(names)) == len(names) and len(set(codes)) == len(codes)
  assert all(len(c) == 2 and c.isalpha() for c in codes)
  assert families.FAMILIES == tuple(names)
  for f in families.REGISTRY:
    assert len(f.modes) >= 2 and len(set(f.modes)) == len(f.modes), f.name
    assert f.weight > 0 and families.MODES[f.name] == f.modes


def test_the_suite_config_takes_its_default_weights_from_the_registry():
  weights = dict(suite_config_lib.get_config().family_weights)
  assert weights == {f.name: f.weight for f in families.REGISTRY}
  assert weights == families.default_weights()


def test_the_schedule_follows_registry_order():
  equal = {f.name: 1.0 for f in families.REGISTRY}
  schedule = generate.family_schedule(equal, 2 * len(families.REGISTRY))
  assert schedule == list(families.FAMILIES) * 2


def test_an_unknown_family_in_the_config_names_the_file_and_the_field(
    tmp_path, capsys):
  path = tmp_path / 'my_suite.py'
  path.write_text(_UNKNOWN_FAMILY)
  with pytest.raises(ValueError, match=r'my_suite\.py: field family_weights: '
                     r"unknown families \['flying_cars'\]"):
    generate.load_config(path)
  out = tmp_path / 'out'
  with pytest.raises(SystemExit):
    generate.main(['--split', 'train', '--num-scenarios', '1', '--seed', '0',
                   '--out', str(out), '--config', str(path)])
  err = capsys.readouterr().err
  assert 'my_suite.py: field family_weights' in err and 'flying_cars' in err
  assert not out.exists()


def test_a_negative_weight_names_the_field(tmp_path):
  path = tmp_path / 'negative.py'
  path.write_text(_NEGATIVE_WEIGHT)
  with pytest.raises(ValueError, match=r'negative\.py: field '
                     r'family_weights\.cruise: a weight must be a number >= 0'):
    generate.load_config(path)
  with pytest.raises(ValueError, match='gives no family a positive weight'):
    generate.family_schedule({'cruise': 0.0}, 3)


def test_build_refuses_an_unknown_family_or_mode():
  rng = np.random.default_rng(0)
  with pytest.raises(ValueError, match="unknown scenario family 'flying'"):
    families.build('flying', rng, 'go')
  with pytest.raises(ValueError, match="unknown mode 'hover' for family "
                     "'cruise'"):
    families.build('cruise', rng, 'hover')
