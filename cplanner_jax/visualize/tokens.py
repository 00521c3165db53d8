"""Token rectangles over the map, in the ego frame.

    python -m cplanner_jax.visualize.tokens \
        WOMD_EXAMPLE.tfrecord \
        --out docs/tokens_real_scenario.png [--timestep 10] [--layout default]

draws, for one scenario at one logged frame (the log replayed up to it):
the roadgraph (`scene.plot_roadgraph`, by map type), every unmasked
token as its rectangle (road, route, neighbours by class, ego), S_route as
dots, and the field of view.
"""

from __future__ import annotations

import argparse
import pathlib

import jax
import numpy as np

from cplanner_jax.data import datatypes
from cplanner_jax.sim import env
from cplanner_jax.sim import geometry
from cplanner_jax.sim.state import SimulatorState
from cplanner_jax.tokenize import LatentDriverType
from cplanner_jax.tokenize import TokenizerConfig
from cplanner_jax.tokenize import TokenType
from cplanner_jax.tokenize import build_static
from cplanner_jax.tokenize import config as tokenize_config
from cplanner_jax.tokenize import raw_tokens
from cplanner_jax.tokenize import tokenize
from cplanner_jax.visualize import scene

# Bright colours: `scene.plot_roadgraph` draws on a dark grey background.
_COLOURS = {
    TokenType.ROAD: ('deepskyblue', 'road-edge token'),
    TokenType.ROUTE: ('lime', 'route token'),
    TokenType.VEHICLE: ('orange', 'vehicle'),
    TokenType.PEDESTRIAN: ('violet', 'pedestrian'),
    TokenType.CYCLIST: ('gold', 'cyclist'),
    TokenType.OTHER: ('white', 'other object'),
    TokenType.EGO: ('red', 'ego (SDC)'),
}
# The 'latentdriver' layout's types drawn with the same colours.
_FROM_LATENTDRIVER = {
    LatentDriverType.ROAD: TokenType.ROAD,
    LatentDriverType.ROUTE: TokenType.ROUTE,
    LatentDriverType.OBJECT: TokenType.VEHICLE,
    LatentDriverType.EGO: TokenType.EGO,
}


_jit_tokenize = jax.jit(tokenize, static_argnames='config')


def log_replay_state(scenario: datatypes.Scenario,
                     timestep: int = datatypes.CURRENT_TIME_INDEX
                     ) -> SimulatorState:
  """The state at `timestep` with the log replayed up to it."""
  scene.check_timestep(timestep,
                       np.shape(scenario.log_trajectory.valid)[-1])
  state = env.reset(scenario)
  return state.replace(sim_trajectory=state.log_trajectory,
                       timestep=jax.numpy.asarray(timestep, jax.numpy.int32))


def plot_tokens(state: SimulatorState, static,
                config: TokenizerConfig = TokenizerConfig(),
                ax=None, title: str | None = None):
  """Draws one unbatched state's tokens; returns the matplotlib axes."""
  import matplotlib.pyplot as plt
  from matplotlib.patches import Polygon, Rectangle

  tokenize_config.require(config, 'plot_tokens')  # before jit hashes it
  obs = jax.tree.map(np.asarray, _jit_tokenize(state, static, config=config))
  tokens, route = map(np.asarray, raw_tokens(obs, config))
  types = obs.types
  if config.layout == 'latentdriver':
    types = np.vectorize(lambda t: _FROM_LATENTDRIVER.get(int(t), 0))(types)
  if ax is None:
    _, ax = plt.subplots(figsize=(14, 5.5))

  # The map in the ego frame (from the same pose the tokenizer used).
  current = jax.tree.map(lambda a: np.asarray(a)[..., 0],
                         state.current_sim_trajectory)
  sdc = int(state.sdc_index)
  origin, yaw = np.array([current.x[sdc], current.y[sdc]]), current.yaw[sdc]
  scene.plot_roadgraph(ax, jax.tree.map(np.asarray, state.roadgraph_points),
                       frame=(origin[0], origin[1], yaw))

  seen = set()
  for row, kind in zip(tokens[obs.mask], types[obs.mask]):
    colour, label = _COLOURS[int(kind)]
    x, y, width, length, heading = row[:5]
    if config.layout == 'latentdriver':
      heading = np.radians(heading)
    box = np.array([x, y, length, width, heading], np.float32)
    corners = np.asarray(geometry.box_corners(box))
    ax.add_patch(Polygon(corners, closed=True, fill=int(kind) >= 3,
                         alpha=0.5 if int(kind) >= 3 else 0.9, lw=1.0,
                         ec=colour, fc=colour,
                         label=None if label in seen else label, zorder=3))
    seen.add(label)
  valid_route = obs.route_mask
  ax.plot(route[valid_route, 0], route[valid_route, 1], 'o', ms=3,
          c='magenta', label='S_route', zorder=4)
  half_length, half_width = config.half_fov
  ax.add_patch(Rectangle((-half_length, -half_width), 2 * half_length,
                         2 * half_width, fill=False, ls='--', ec='white',
                         label='field of view', zorder=2))
  ax.set_xlim(-half_length - 8, half_length + 8)
  ax.set_ylim(-half_width - 12, half_width + 12)
  ax.set_aspect('equal')
  ax.set_xlabel('x (m, ego forward)')
  ax.set_ylabel('y (m, ego left)')
  counts = {name: int(((types == t) & obs.mask).sum())
            for name, t in (('road', TokenType.ROAD),
                            ('route', TokenType.ROUTE),
                            ('ego', TokenType.EGO))}
  counts['neighbours'] = int(obs.mask.sum()) - sum(counts.values())
  ax.set_title(title or (f'{config.layout} layout, frame '
                         f'{int(state.timestep)}: ' +
                         ', '.join(f'{v} {k}' for k, v in counts.items())))
  ax.legend(loc='upper left', bbox_to_anchor=(1.0, 1.0), fontsize=8,
            facecolor='0.6')
  return ax


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
  parser.add_argument('record', help='WOMD tfrecord (first scenario used)')
  parser.add_argument('--out', required=True, help='PNG to write')
  parser.add_argument('--timestep', type=int, nargs='+',
                      default=[datatypes.CURRENT_TIME_INDEX],
                      help='logged frames to draw (one panel each)')
  parser.add_argument('--layout', default='default',
                      choices=('default', 'latentdriver'))
  args = parser.parse_args(argv)

  import matplotlib
  matplotlib.use('Agg')
  import matplotlib.pyplot as plt
  from cplanner_jax.data import reader

  scenario = next(iter(reader.read_scenarios(args.record)))
  config = TokenizerConfig.for_layout(args.layout)
  static = build_static(scenario, config)
  fig, axes = plt.subplots(len(args.timestep), 1,
                           figsize=(14, 5.0 * len(args.timestep)),
                           squeeze=False)
  for ax, timestep in zip(axes[:, 0], args.timestep):
    plot_tokens(log_replay_state(scenario, timestep), static, config, ax=ax,
                title=None)
  fig.suptitle(f'scenario {scenario.id}: tokens in the ego frame')
  fig.tight_layout()
  out = pathlib.Path(args.out)
  out.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(out, dpi=110)
  print(f'wrote {out}')


if __name__ == '__main__':
  main()
