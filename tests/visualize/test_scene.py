"""`visualize.scene`: a generated scenario drawn as boxes over its map, to a
PNG of the asked size; a frame that is not in the log is refused."""

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib import colors, patches  # noqa: E402

from cplanner_jax.data import datatypes  # noqa: E402
from cplanner_jax.scenarios import generate  # noqa: E402
from cplanner_jax.visualize import scene  # noqa: E402
from tests.visualize import visualize_helpers  # noqa: E402


@pytest.fixture(scope='module')
def suite_config():
  return generate.load_config()


def test_plot_scenario_renders(tmp_path, suite_config):
  from cplanner_jax.visualize import scene as scene_plot
  scenario, _ = generate.generate_one('u_turn', 'train', 0, 1, suite_config)
  path = tmp_path / 'u.png'
  scene_plot.save_scenario_png(scenario, path, title='u_turn')
  assert path.stat().st_size > 2_000
  import matplotlib.pyplot as plt
  fig, ax = plt.subplots()
  scene_plot.plot_roadgraph(ax, scenario.roadgraph_points, frame=(0, 0, 0))
  assert len(ax.lines) > 10
  plt.close(fig)


def test_the_png_has_the_asked_size(tmp_path):
  scenario = visualize_helpers.scenario()
  default = tmp_path / 'default.png'
  scene.save_scenario_png(scenario, default)
  assert visualize_helpers.png_size(default) == (360, 360)  # 4 in at 90 dpi
  small = tmp_path / 'small.png'
  scene.save_scenario_png(scenario, small, size=2.0, dpi=50, timestep=40)
  assert visualize_helpers.png_size(small) == (100, 100)


@pytest.mark.parametrize('timestep', [datatypes.CURRENT_TIME_INDEX, 60])
def test_one_box_per_object_valid_at_the_frame(timestep):
  scenario = visualize_helpers.scenario('lead_brake')  # one key actor
  fig, ax = plt.subplots()
  scene.plot_scenario(scenario, ax, timestep=timestep)
  boxes = [p for p in ax.patches if isinstance(p, patches.Polygon)]
  valid = np.asarray(scenario.log_trajectory.valid)[:, timestep]
  assert len(boxes) == valid.sum() > 1
  sdc_colour = scene._SDC_COLOUR  # pylint: disable=protected-access
  red = [b for b in boxes if colors.same_color(b.get_facecolor(), sdc_colour)]
  assert len(red) == 1
  # The SDC's frame: its box is centred on the origin.
  np.testing.assert_allclose(red[0].get_xy()[:4].mean(0), [0, 0], atol=1e-6)
  interest = np.asarray(scenario.object_metadata.objects_of_interest) & valid
  outlined = [b for b in boxes if colors.same_color(b.get_edgecolor(),
                                                    '#ffdd00')]
  assert len(outlined) == interest.sum() == 1
  plt.close(fig)


@pytest.mark.parametrize('timestep', [91, -1])
def test_a_frame_outside_the_log_names_the_timestep(timestep, tmp_path):
  scenario = visualize_helpers.scenario()
  with pytest.raises(ValueError, match=rf'timestep={timestep} is not a '
                                       r'frame: the frames are 0\.\.90'):
    scene.save_scenario_png(scenario, tmp_path / 'x.png', timestep=timestep)
  assert not (tmp_path / 'x.png').exists()
