"""`visualize.rollout`: an evaluated rollout's frames (one box per valid
object, the K candidate plans and the executed one from the SDC, the
events in the caption) and its video; missing outputs name the flag.

The evaluator's outputs are written here by hand from a generated
scenario's log (the simulated trajectory is the log, the plans straight
lines); `tests/evaluation/test_evaluate_policies.py` renders a real
evaluation's outputs (slow)."""

import json
import pathlib
import warnings

import jax
import numpy as np
import pytest
from matplotlib import colors

from cplanner_jax.data import datatypes
from cplanner_jax.data import writer
from cplanner_jax.evaluation import outputs
from cplanner_jax.evaluation import rollout as rollout_lib
from cplanner_jax.visualize import rollout
from tests.visualize import visualize_helpers

NUM_CANDIDATES, HORIZON = 4, 3
OVERLAP_FRAME, OFFROAD_FRAME = 40, 50


def _write_eval_dir(eval_dir: pathlib.Path, scenario) -> None:
  """Writes `scenario` into `eval_dir` as the evaluator does with
  `save_trajectories=True`: the log as the simulated trajectory, plans
  `[80, H, 2]` straight ahead and candidates `[80, K, H, 2]` fanned out,
  an overlap at OVERLAP_FRAME and off-road at OFFROAD_FRAME."""
  scenario_id = datatypes.decode_scenario_id(scenario.scenario_id)
  log = scenario.log_trajectory
  arrays = {f: np.asarray(getattr(log, f))
            for f in rollout_lib.TRAJECTORY_FIELDS}
  frames = list(range(datatypes.CURRENT_TIME_INDEX,
                      np.shape(log.valid)[-1]))
  ahead = np.stack([np.arange(1.0, HORIZON + 1), np.zeros(HORIZON)], -1)
  fan = np.arange(NUM_CANDIDATES)[:, None, None] * np.array([0.0, 0.5])
  num_steps = len(frames) - 1
  arrays['plans_plan'] = np.broadcast_to(ahead, (num_steps, HORIZON, 2))
  arrays['plans_candidates'] = np.broadcast_to(
      ahead + fan, (num_steps, NUM_CANDIDATES, HORIZON, 2))
  row = {'scenario_id': scenario_id, 'policy': 'consistency',
         'steps': {'frames': frames,
                   'overlap': [f == OVERLAP_FRAME for f in frames],
                   'offroad': [f == OFFROAD_FRAME for f in frames]}}
  (eval_dir / outputs.TRAJECTORIES_DIR).mkdir(parents=True)
  (eval_dir / outputs.ROWS_FILE).write_text(json.dumps(row) + '\n')
  np.savez(eval_dir / outputs.TRAJECTORIES_DIR / f'{scenario_id}.npz',
           **arrays)


@pytest.fixture
def evaluated(tmp_path):
  """(scenario, eval_dir, record path) of one hand-written evaluation."""
  scenario = visualize_helpers.scenario('lead_brake')
  _write_eval_dir(tmp_path / 'eval', scenario)
  record = tmp_path / 'data.tfrecord'
  writer.write_scenarios(record, [scenario])
  return scenario, tmp_path / 'eval', record


def test_a_frame_draws_every_valid_object_and_the_plans(evaluated):
  scenario, eval_dir, _ = evaluated
  row, arrays = rollout.load_rollout(eval_dir)
  renderer = rollout.RolloutRenderer(scenario, row, arrays, size=3.0, dpi=50)
  sdc = renderer.sdc
  for frame in (datatypes.CURRENT_TIME_INDEX, 30):
    image = renderer.draw(frame)
    assert image.shape == (150, 150, 3) and image.dtype == np.uint8
    valid = arrays['valid'][:, frame].astype(bool)
    assert len(renderer.boxes.get_paths()) == valid.sum() > 1
    segments = renderer.candidates.get_segments()
    assert len(segments) == NUM_CANDIDATES
    # Each plan starts at the SDC (the ego frame's origin) and keeps its
    # length in the world.
    start = [arrays['x'][sdc, frame], arrays['y'][sdc, frame]]
    plan = renderer.plan.get_xydata()
    assert plan.shape == (HORIZON + 1, 2)
    np.testing.assert_allclose(plan[0], start, atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(plan[-1] - plan[0]), HORIZON,
                               rtol=1e-5)
    for segment in segments:
      np.testing.assert_allclose(segment[0], start, atol=1e-4)
    assert renderer.caption.get_text() == (
        f'{row["scenario_id"]}  consistency  frame {frame}')
  renderer.close()


def test_the_events_outline_the_sdc_and_name_themselves(evaluated):
  scenario, eval_dir, _ = evaluated
  renderer = rollout.RolloutRenderer(scenario, *rollout.load_rollout(eval_dir))
  for frame, event, colour in ((OVERLAP_FRAME, 'COLLISION', '#ffdd00'),
                               (OFFROAD_FRAME, 'OFF-ROAD', '#ff00ff')):
    renderer.draw(frame)
    assert renderer.caption.get_text().endswith(f'frame {frame}  {event}')
    edges = renderer.boxes.get_edgecolor()
    outlined = [c for c in edges if not colors.same_color(c, 'black')]
    assert len(outlined) == 1, edges
    assert colors.same_color(outlined[0], colour)
  # Frame 50's neighbour: no event, no outline.
  renderer.draw(OFFROAD_FRAME + 1)
  assert all(colors.same_color(c, 'black')
             for c in renderer.boxes.get_edgecolor())
  # The last frame has no plan left to draw.
  renderer.draw(renderer.frames[-1])
  assert not renderer.candidates.get_segments()
  assert len(renderer.plan.get_xydata()) == 0
  renderer.close()


def test_a_frame_outside_the_rollout_names_the_frame(evaluated):
  scenario, eval_dir, _ = evaluated
  renderer = rollout.RolloutRenderer(scenario, *rollout.load_rollout(eval_dir))
  with pytest.raises(ValueError,
                     match=r'frame=91 is not a frame: the frames are 0\.\.90'):
    renderer.draw(91)
  renderer.close()


# imageio-ffmpeg starts ffmpeg by fork/exec, which JAX warns about.
@pytest.mark.filterwarnings('ignore:os.fork')
def test_render_writes_one_png_per_frame_and_the_video(evaluated, tmp_path):
  scenario, eval_dir, record = evaluated
  scenario_id = datatypes.decode_scenario_id(scenario.scenario_id)
  result = rollout.render(eval_dir, str(record), tmp_path / 'video',
                          keep_png=True)
  assert result['frames'] == 81
  pngs = sorted((tmp_path / 'video' / f'{scenario_id}_frames').glob('*.png'))
  assert [p.name for p in pngs] == [f'{f:03d}.png' for f in range(10, 91)]
  assert visualize_helpers.png_size(pngs[0]) == (400, 400)  # 5 in at 80 dpi
  video = pathlib.Path(result['video'])
  assert video.stem == scenario_id and video.stat().st_size > 1_000


def test_missing_outputs_name_the_flag_and_the_path(evaluated, tmp_path):
  _, eval_dir, record = evaluated
  with pytest.raises(FileNotFoundError,
                     match=rf"--eval-dir '{tmp_path}/nothing': expected "
                           r'per_scenario.jsonl and trajectories/ .*'
                           r'save_trajectories=True'):
    rollout.load_rollout(tmp_path / 'nothing')
  with pytest.raises(FileNotFoundError,
                     match=r"--scenario-id 'nope': no row with a saved "
                           rf"trajectory in '{eval_dir}'"):
    rollout.load_rollout(eval_dir, 'nope')
  with pytest.raises(FileNotFoundError,
                     match=rf"--data '{record}': no scenario 'nope'"):
    rollout.find_scenario(str(record), 'nope')
  with pytest.raises(SystemExit, match=r"visualize: --eval-dir '.*nothing'"):
    rollout.main(['--eval-dir', str(tmp_path / 'nothing'),
                  '--data', str(record)])


def test_writing_the_video_forks_ffmpeg_without_a_warning(tmp_path):
  pytest.importorskip('imageio_ffmpeg')
  jax.numpy.zeros(1).block_until_ready()  # JAX's fork warning armed
  images = [np.full((16, 16, 3), k, np.uint8) for k in range(3)]
  with warnings.catch_warnings(record=True) as caught:
    warnings.simplefilter('always')
    video = rollout.write_video(images, tmp_path / 'clip', fps=10)
  assert video.exists()
  assert not [w for w in caught if 'fork' in str(w.message)], caught
  # Only that call is quiet: a fork elsewhere still warns.
  with pytest.warns(RuntimeWarning, match='os.fork'):
    import os  # pylint: disable=g-import-not-at-top
    pid = os.fork()
    if pid == 0:
      os._exit(0)  # pylint: disable=protected-access
    os.waitpid(pid, 0)
