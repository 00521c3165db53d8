"""`visualize.tokens`: a generated scenario's tokens drawn in the ego frame,
one rectangle per unmasked token, S_route as dots, the field of view; the
command writes one panel per asked frame; a frame outside the log is
refused."""

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib import patches  # noqa: E402

from cplanner_jax.data import writer  # noqa: E402
from cplanner_jax.tokenize import TokenizerConfig  # noqa: E402
from cplanner_jax.tokenize import build_static  # noqa: E402
from cplanner_jax.tokenize import tokenize  # noqa: E402
from cplanner_jax.visualize import tokens  # noqa: E402
from tests.visualize import visualize_helpers  # noqa: E402


@pytest.mark.parametrize('layout', ['default', 'latentdriver'])
def test_one_rectangle_per_unmasked_token_and_the_field_of_view(layout):
  scenario = visualize_helpers.scenario('lead_brake')
  config = TokenizerConfig.for_layout(layout)
  static = build_static(scenario, config)
  state = tokens.log_replay_state(scenario, 30)
  assert int(state.timestep) == 30
  observation = jax.jit(tokenize, static_argnames='config')(
      state, static, config=config)
  mask = np.asarray(observation.mask)
  ax = tokens.plot_tokens(state, static, config)
  # Token boxes are Polygons; the field of view is the one Rectangle.
  boxes = [p for p in ax.patches if isinstance(p, patches.Polygon)]
  assert len(boxes) == mask.sum() > 3
  fields = [p for p in ax.patches if isinstance(p, patches.Rectangle)]
  assert len(fields) == 1 and fields[0].get_label() == 'field of view'
  half_length, half_width = config.half_fov
  assert (fields[0].get_width(), fields[0].get_height()) == (
      2 * half_length, 2 * half_width)
  (route,) = [line for line in ax.lines if line.get_label() == 'S_route']
  assert len(route.get_xdata()) == np.asarray(observation.route_mask).sum() > 0
  assert ax.get_title().startswith(f'{layout} layout, frame 30: ')
  plt.close(ax.figure)


def test_the_command_draws_one_panel_per_frame(tmp_path, capsys):
  record = tmp_path / 'one.tfrecord'
  writer.write_scenarios(record, [visualize_helpers.scenario()])
  out = tmp_path / 'figures' / 'tokens.png'
  tokens.main([str(record), '--out', str(out), '--timestep', '10', '40'])
  assert f'wrote {out}' in capsys.readouterr().out
  # Two panels of 14 x 5 in at 110 dpi.
  assert visualize_helpers.png_size(out) == (1540, 1100)


@pytest.mark.parametrize('timestep', [91, -3])
def test_a_frame_outside_the_log_names_the_timestep(timestep):
  with pytest.raises(ValueError, match=rf'timestep={timestep} is not a '
                                       r'frame: the frames are 0\.\.90'):
    tokens.log_replay_state(visualize_helpers.scenario(), timestep)
