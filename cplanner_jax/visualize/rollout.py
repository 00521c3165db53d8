"""An evaluated closed-loop rollout as PNG frames and a video.

    python -m cplanner_jax.visualize --eval-dir out/demo/eval/consistency \
        --data 'out/demo/validation/validation.tfrecord*' \
        [--scenario-id ID] [--out out/video] [--fps 10] [--png]

Reads the evaluator's outputs of a run with `save_trajectories=True`
(`trajectories/<id>.npz`: the simulated trajectory and, for a learned
planner, its per-step plans; `per_scenario.jsonl`: the per-frame metrics)
and the scenario's record (map, sizes, types, route). Each frame shows the
map, the boxes coloured by type, the
SDC's logged path (its route), the K candidate plans faded behind the
executed one, and the SDC outlined in yellow at an overlap and in magenta
off the road. Writes an MP4 through imageio-ffmpeg, or a GIF where ffmpeg
is missing; `--png` also keeps every frame.

Speed: the view is fixed (the SDC's whole simulated path plus a margin), so
the map is drawn once and saved; a frame restores it and draws only the
boxes, the plans and the caption (matplotlib blitting).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import warnings

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import collections as mcollections  # noqa: E402

from cplanner_jax.data import datatypes  # noqa: E402
from cplanner_jax.data import reader  # noqa: E402
from cplanner_jax.visualize import scene  # noqa: E402

_OVERLAP_EDGE = '#ffdd00'
_OFFROAD_EDGE = '#ff00ff'


def load_rollout(eval_dir: pathlib.Path, scenario_id: str | None = None
                 ) -> tuple[dict, dict]:
  """(per_scenario row, trajectory npz arrays) of one evaluated scenario
  (the first one saved when `scenario_id` is None)."""
  eval_dir = pathlib.Path(eval_dir)
  rows_path = eval_dir / 'per_scenario.jsonl'
  traj_dir = eval_dir / 'trajectories'
  if not rows_path.exists() or not traj_dir.is_dir():
    raise FileNotFoundError(
        f'--eval-dir {str(eval_dir)!r}: expected per_scenario.jsonl and '
        'trajectories/ (run the evaluator with '
        '--config.save_trajectories=True)')
  rows = [json.loads(line) for line in rows_path.read_text().splitlines()]
  for row in rows:
    if scenario_id is None or row['scenario_id'] == scenario_id:
      path = traj_dir / f'{row["scenario_id"]}.npz'
      if path.exists():
        return row, dict(np.load(path))
  raise FileNotFoundError(f'--scenario-id {scenario_id!r}: no row with a '
                          f'saved trajectory in {str(eval_dir)!r}')


def find_scenario(data: str, scenario_id: str) -> datatypes.Scenario:
  for scenario in reader.read_scenarios(data, skip_bad=True):
    if datatypes.decode_scenario_id(scenario.scenario_id) == scenario_id:
      return scenario
  raise FileNotFoundError(f'--data {data!r}: no scenario {scenario_id!r}')


def _boxes(x, y, yaw, length, width) -> np.ndarray:
  """Corners `[N, 4, 2]` of oriented boxes."""
  half = np.stack([length, width], -1)[:, None, :] / 2
  signs = np.array([[1, -1], [1, 1], [-1, 1], [-1, -1]], np.float64)
  local = signs[None] * half
  c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
  return np.stack([c * local[..., 0] - s * local[..., 1] + x[:, None],
                   s * local[..., 0] + c * local[..., 1] + y[:, None]], -1)


def _to_world(points: np.ndarray, pose) -> np.ndarray:
  """Ego-frame points `[..., 2]` at `pose = (x, y, yaw)` to world."""
  px, py, pyaw = pose
  c, s = np.cos(pyaw), np.sin(pyaw)
  return np.stack([c * points[..., 0] - s * points[..., 1] + px,
                   s * points[..., 0] + c * points[..., 1] + py], -1)


class RolloutRenderer:
  """One figure for a whole rollout; `draw(frame)` returns an RGB image."""

  def __init__(self, scenario: datatypes.Scenario, row: dict,
               arrays: dict, size: float = 5.0, dpi: int = 80,
               margin: float = 25.0):
    self.arrays = arrays
    self.row = row
    log = scenario.log_trajectory
    meta = scenario.object_metadata
    self.sdc = int(np.argmax(np.asarray(meta.is_sdc)))
    self.length = np.asarray(log.length)[:, datatypes.CURRENT_TIME_INDEX]
    self.width = np.asarray(log.width)[:, datatypes.CURRENT_TIME_INDEX]
    types = np.asarray(meta.object_types)
    self.colours = np.array([
        scene._SDC_COLOUR if i == self.sdc else  # pylint: disable=protected-access
        scene._OBJECT_COLOURS.get(int(t), '#999999')  # pylint: disable=protected-access
        for i, t in enumerate(types)])
    steps = row['steps']
    self.frames = steps['frames']
    self.overlap = {f: bool(v) for f, v in zip(steps['frames'],
                                                steps['overlap']) if v}
    self.offroad = {f: bool(v) for f, v in zip(steps['frames'],
                                                steps['offroad']) if v}

    self.fig, self.ax = plt.subplots(figsize=(size, size), dpi=dpi)
    self.fig.subplots_adjust(0, 0, 1, 1)
    scene.plot_roadgraph(self.ax, scenario.roadgraph_points)
    valid = np.asarray(log.valid)[self.sdc]
    self.ax.plot(np.asarray(log.x)[self.sdc][valid],
                 np.asarray(log.y)[self.sdc][valid], color='#7fff7f',
                 lw=1.0, alpha=0.6, zorder=2, label='route (log)')
    self.ax.set_aspect('equal')
    self.ax.set_xticks([])
    self.ax.set_yticks([])
    sim_valid = arrays['valid'][self.sdc].astype(bool)
    xs, ys = arrays['x'][self.sdc][sim_valid], arrays['y'][self.sdc][sim_valid]
    half = max(np.ptp(xs), np.ptp(ys)) / 2 + margin
    cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2
    self.ax.set_xlim(cx - half, cx + half)
    self.ax.set_ylim(cy - half, cy + half)
    self.boxes = mcollections.PolyCollection([], zorder=3, linewidths=0.4,
                                             animated=True)
    self.ax.add_collection(self.boxes)
    self.candidates = mcollections.LineCollection(
        [], colors='#ffffff', linewidths=1.0, alpha=0.35, zorder=4,
        animated=True)
    self.ax.add_collection(self.candidates)
    (self.plan,) = self.ax.plot([], [], color='#ff7f0e', lw=2.0, zorder=5,
                                marker='o', ms=2, animated=True)
    self.caption = self.ax.text(
        0.01, 0.99, '', transform=self.ax.transAxes, va='top', fontsize=8,
        color='white', animated=True,
        bbox=dict(fc='black', alpha=0.5, lw=0))
    self.fig.canvas.draw()
    self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)

  def draw(self, frame: int) -> np.ndarray:
    a = self.arrays
    scene.check_timestep(frame, a['valid'].shape[1], field='frame')
    valid = a['valid'][:, frame].astype(bool)
    corners = _boxes(a['x'][valid, frame], a['y'][valid, frame],
                     a['yaw'][valid, frame], self.length[valid],
                     self.width[valid])
    edges = np.array(['black'] * int(valid.sum()), dtype=object)
    widths = np.full(int(valid.sum()), 0.4)
    sdc_slot = int(np.sum(valid[:self.sdc]))
    events = []
    if valid[self.sdc]:
      if self.overlap.get(frame):
        edges[sdc_slot], widths[sdc_slot] = _OVERLAP_EDGE, 2.0
        events.append('COLLISION')
      if self.offroad.get(frame):
        edges[sdc_slot], widths[sdc_slot] = _OFFROAD_EDGE, 2.0
        events.append('OFF-ROAD')
    self.boxes.set_verts(list(corners))
    self.boxes.set_facecolor(list(self.colours[valid]))
    self.boxes.set_edgecolor(list(edges))
    self.boxes.set_linewidth(list(widths))
    pose = (a['x'][self.sdc, frame], a['y'][self.sdc, frame],
            a['yaw'][self.sdc, frame])
    step = frame - datatypes.CURRENT_TIME_INDEX
    if 'plans_plan' in a and 0 <= step < len(a['plans_plan']):
      # Each plan drawn from the SDC's position at this step.
      start = lambda p: np.concatenate(
          [np.zeros(p.shape[:-2] + (1, 2)), p], -2)
      candidates = _to_world(start(a['plans_candidates'][step]), pose)
      self.candidates.set_segments(list(candidates))
      plan = _to_world(start(a['plans_plan'][step]), pose)
      self.plan.set_data(plan[:, 0], plan[:, 1])
    else:
      self.candidates.set_segments([])
      self.plan.set_data([], [])
    self.caption.set_text(
        f'{self.row["scenario_id"]}  {self.row["policy"]}  frame {frame}'
        + ('  ' + ' '.join(events) if events else ''))
    canvas = self.fig.canvas
    canvas.restore_region(self.background)
    for artist in (self.boxes, self.candidates, self.plan, self.caption):
      self.ax.draw_artist(artist)
    return np.asarray(canvas.buffer_rgba())[..., :3].copy()

  def close(self):
    plt.close(self.fig)


def write_video(images: list[np.ndarray], path: pathlib.Path, fps: int
                ) -> pathlib.Path:
  """An MP4 (imageio-ffmpeg), else a GIF beside it; returns the path."""
  import imageio.v2 as imageio  # pylint: disable=g-import-not-at-top
  try:
    import imageio_ffmpeg  # pylint: disable=g-import-not-at-top
    imageio_ffmpeg.get_ffmpeg_exe()
  except (ImportError, RuntimeError):
    path = path.with_suffix('.gif')
    imageio.mimsave(path, images, duration=1000 / fps, loop=0)
    return path
  path = path.with_suffix('.mp4')
  # Even sizes for yuv420p; macro_block_size 1 keeps the figure's size.
  h, w = images[0].shape[:2]
  images = [im[:h - h % 2, :w - w % 2] for im in images]
  with warnings.catch_warnings():
    # JAX warns at every fork that the child may deadlock; imageio-ffmpeg's
    # child only execs ffmpeg, which runs no JAX.
    warnings.filterwarnings('ignore', message=r'os\.fork\(\) was called',
                            category=RuntimeWarning)
    with imageio.get_writer(path, fps=fps, codec='libx264',
                            macro_block_size=1, pixelformat='yuv420p') as out:
      for image in images:
        out.append_data(image)
  return path


def render(eval_dir, data: str, out: pathlib.Path,
           scenario_id: str | None = None, fps: int = 10,
           keep_png: bool = False) -> dict:
  """Renders one evaluated scenario; returns {'video', 'frames',
  'seconds', 'frames_per_s'} (render time, video encoding excluded)."""
  import time  # pylint: disable=g-import-not-at-top
  row, arrays = load_rollout(pathlib.Path(eval_dir), scenario_id)
  scenario = find_scenario(data, row['scenario_id'])
  out = pathlib.Path(out)
  out.mkdir(parents=True, exist_ok=True)
  renderer = RolloutRenderer(scenario, row, arrays)
  start = time.perf_counter()
  images = [renderer.draw(frame) for frame in renderer.frames]
  seconds = time.perf_counter() - start
  renderer.close()
  if keep_png:
    import imageio.v2 as imageio  # pylint: disable=g-import-not-at-top
    frame_dir = out / f'{row["scenario_id"]}_frames'
    frame_dir.mkdir(exist_ok=True)
    for frame, image in zip(renderer.frames, images):
      imageio.imwrite(frame_dir / f'{frame:03d}.png', image)
  video = write_video(images, out / row['scenario_id'], fps)
  return {'video': str(video), 'frames': len(images), 'seconds': seconds,
          'frames_per_s': len(images) / max(seconds, 1e-9)}


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(prog='python -m cplanner_jax.visualize',
                                   description=__doc__.splitlines()[0])
  parser.add_argument('--eval-dir', required=True, type=pathlib.Path)
  parser.add_argument('--data', required=True,
                      help='the evaluated records (any reader spec)')
  parser.add_argument('--scenario-id', default=None)
  parser.add_argument('--out', type=pathlib.Path,
                      default=pathlib.Path('out/video'))
  parser.add_argument('--fps', type=int, default=10)
  parser.add_argument('--png', action='store_true',
                      help='also write every frame as a PNG')
  args = parser.parse_args(argv)
  try:
    result = render(args.eval_dir, args.data, args.out, args.scenario_id,
                    args.fps, args.png)
  except FileNotFoundError as error:
    raise SystemExit(f'visualize: {error}') from None
  print(f'wrote {result["video"]}: {result["frames"]} frames rendered at '
        f'{result["frames_per_s"]:.1f} frames/s')
  return 0
