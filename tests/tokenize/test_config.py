"""TokenizerConfig's defaults are the paper's numbers, from one owner.

The numbers are written once, as `TokenizerConfig`'s field defaults;
`cplanner_jax/configs/tokenizer.py` builds its ConfigDict from them and the
repository's `configs/tokenizer.py` re-exports it for `--config` command
lines. These tests state the numbers themselves (so an edit of the config
module fails here) and check every route in: the package module, the
repository file, `for_layout`, `--config` overrides and `from_config`.
"""

import dataclasses
import math
import pathlib

import pytest
from absl import flags
from ml_collections import config_flags

from cplanner_jax import config_files
from cplanner_jax.configs import tokenizer as tokenizer_config
from cplanner_jax.tokenize import TokenizerConfig

REPO_CONFIG = (pathlib.Path(__file__).resolve().parents[2] / 'configs' /
               'tokenizer.py')


def test_defaults_are_the_paper_numbers():
  config = TokenizerConfig()
  assert config.layout == 'default' and config.normalize
  # Field of view: x in [-40, 40], y in [-10, 10] m (docs/PAPER.md).
  assert (config.fov_length, config.fov_width) == (80.0, 20.0)
  assert config.half_fov == (40.0, 10.0)
  # 40 road + 20 route + 127 neighbours + 1 ego = 188 tokens of 6 columns.
  assert (config.num_road_tokens, config.num_route_tokens,
          config.num_neighbours) == (40, 20, 127)
  assert config.num_tokens == 188
  assert config.num_features == 6
  # Rectangles and their static padding.
  assert config.rdp_epsilon == 0.5
  assert config.max_segment_length == 10.0
  assert config.road_width == 0.5
  assert (config.max_road_segments, config.max_route_segments) == (1000, 128)
  # S_route: 20 points every 2 m.
  assert (config.num_route_points, config.route_point_spacing) == (20, 2.0)
  # Normalisation: x/40, y/10, w and h /10, yaw/pi, speed/30, id/100, S_route
  # x, y /40.
  assert (config.x_scale, config.y_scale, config.size_scale) == (40.0, 10.0,
                                                                 10.0)
  assert config.yaw_scale == math.pi
  assert (config.speed_scale, config.id_scale) == (30.0, 100.0)
  assert config.route_xy_scale == 40.0
  # The documented relations between them.
  assert (config.x_scale, config.y_scale) == config.half_fov
  assert config.size_scale == config.max_segment_length
  assert config.route_xy_scale == (config.num_route_points *
                                   config.route_point_spacing)


def test_package_config_names_exactly_the_fields():
  # A number added to the config module without a dataclass field (or the
  # reverse) would be silently dropped or undocumented.
  fields = {f.name for f in dataclasses.fields(TokenizerConfig)}
  for layout in ('default', 'latentdriver'):
    assert set(tokenizer_config.get_config(layout).keys()) == fields


@pytest.mark.parametrize('layout', ['default', 'latentdriver'])
def test_repository_file_is_the_package_default(layout):
  # configs/tokenizer.py is loaded as a file (the way `--config` loads it),
  # not through the package name.
  from_file = config_files.load(REPO_CONFIG, layout)
  assert from_file.to_dict() == tokenizer_config.get_config(layout).to_dict()
  assert (TokenizerConfig.from_config(from_file) ==
          TokenizerConfig.for_layout(layout))
  assert config_files.load('tokenizer', layout).to_dict() == from_file.to_dict()


def test_latentdriver_differs_in_the_documented_fields_only():
  default = dataclasses.asdict(TokenizerConfig())
  latentdriver = TokenizerConfig.for_layout('latentdriver')
  changed = {k: v for k, v in dataclasses.asdict(latentdriver).items()
             if default[k] != v}
  # That harness feeds raw m / deg / m/s: no normalisation, same numbers.
  assert changed == {'layout': 'latentdriver', 'normalize': False}
  assert latentdriver.num_features == 7
  assert latentdriver.num_tokens == 188
  assert TokenizerConfig.for_layout() == TokenizerConfig()


def test_config_edit_round_trips():
  config = tokenizer_config.get_config()
  config.num_neighbours = 63
  config.rdp_epsilon = 1.0
  config.speed_scale = 25.0
  parsed = TokenizerConfig.from_config(config)
  assert (parsed.num_neighbours, parsed.rdp_epsilon, parsed.speed_scale) == (
      63, 1.0, 25.0)
  assert parsed.num_tokens == 40 + 20 + 63 + 1
  assert dict(parsed.to_dict()) == config.to_dict()
  assert TokenizerConfig.from_config(parsed.to_dict()) == parsed
  assert TokenizerConfig.from_config(parsed) is parsed
  assert TokenizerConfig.for_layout(num_neighbours=63, rdp_epsilon=1.0,
                                    speed_scale=25.0) == parsed


# ml_collections' file loader uses the deprecated `load_module`.
@pytest.mark.filterwarnings('ignore:the load_module:DeprecationWarning')
def test_command_line_overrides_round_trip():
  # The way a program takes it: `--config configs/tokenizer.py:latentdriver
  # --config.<field>=...` (absl loads the file by path, variant as argument).
  argv = ['prog', f'--config={REPO_CONFIG}:latentdriver',
          '--config.max_road_segments=96', '--config.fov_width=30.0']
  flag_values = flags.FlagValues()
  # `sys_argv` names the overrides to define (default: the real sys.argv).
  config_flags.DEFINE_config_file('config', None, 'tokenizer config',
                                  flag_values=flag_values, sys_argv=argv)
  flag_values(argv)
  parsed = TokenizerConfig.from_config(flag_values.config)
  assert parsed == dataclasses.replace(
      TokenizerConfig.for_layout('latentdriver'), max_road_segments=96,
      fov_width=30.0)
  assert parsed.half_fov == (40.0, 15.0)


def test_bad_fields_and_layouts_are_named():
  with pytest.raises(ValueError, match=r"tokenizer config: unknown field\(s\) \['fov'\]"):
    TokenizerConfig.from_config({'fov': 3})
  with pytest.raises(ValueError, match=r"unknown field\(s\) \['num_tokens'\]"):
    TokenizerConfig.for_layout('latentdriver', num_tokens=200)
  with pytest.raises(ValueError, match="unknown layout 'plant'"):
    TokenizerConfig.for_layout('plant')
  with pytest.raises(ValueError, match="unknown layout 'plant'"):
    config_files.load(REPO_CONFIG, 'plant')
  with pytest.raises(ValueError, match="tokenizer.layout .*'plant'"):
    TokenizerConfig(layout='plant')
  with pytest.raises(ValueError, match='normalize must be False'):
    TokenizerConfig(layout='latentdriver')
  with pytest.raises(ValueError, match='tokenizer.rdp_epsilon'):
    TokenizerConfig(rdp_epsilon=-1)
  with pytest.raises(ValueError, match='tokenizer.fov_width'):
    TokenizerConfig(fov_width=0.0)
  with pytest.raises(ValueError, match='tokenizer.num_neighbours'):
    TokenizerConfig.for_layout(num_neighbours=0)
