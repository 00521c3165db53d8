"""Tokens of the real WOMD scenario along its whole log replay."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
import shapely

from cplanner_jax.data import datatypes
from cplanner_jax.sim import geometry
from cplanner_jax.tokenize import LatentDriverType
from cplanner_jax.tokenize import TokenType
from cplanner_jax.tokenize import TokenizerConfig
from cplanner_jax.tokenize import build_static
from cplanner_jax.tokenize import raw_tokens
from cplanner_jax.tokenize import slots
from cplanner_jax.tokenize import tokenize
from tokenize_helpers import read_first_scenario

pytestmark = pytest.mark.womd

DEFAULT = TokenizerConfig()
LATENTDRIVER = TokenizerConfig.for_layout('latentdriver')
FRAMES = np.arange(datatypes.CURRENT_TIME_INDEX, datatypes.NUM_FRAMES)


_REPLAYS = {}


@pytest.fixture
def replay(womd_example_path):
  """`(scenario, states [81])`: the log replayed, frames 10..90 (read once;
  `womd_example_path` is function-scoped, so the cache is by hand)."""
  if womd_example_path not in _REPLAYS:
    from cplanner_jax.visualize.tokens import log_replay_state
    scenario = read_first_scenario(womd_example_path)
    state = log_replay_state(scenario)
    states = jax.vmap(lambda t: state.replace(timestep=t))(
        jnp.asarray(FRAMES))
    _REPLAYS[womd_example_path] = (scenario, states)
  return _REPLAYS[womd_example_path]


_CACHE = {}


def _observe(replay, config):
  """Observations `[81, ...]` (computed once per layout) and the static."""
  if config not in _CACHE:
    scenario, states = replay
    static = build_static(scenario, config)
    obs = jax.jit(tokenize, static_argnames='config')(states, static,
                                                      config=config)
    _CACHE[config] = (jax.tree.map(np.asarray, obs), static)
  return _CACHE[config]


def _sdc_pose(scenario):
  log = scenario.log_trajectory
  sdc = int(scenario.sdc_index)
  xy = np.stack([log.x[sdc], log.y[sdc]], -1)[FRAMES]
  return xy, log.yaw[sdc][FRAMES], sdc


def test_default_tokens_inside_fov_and_masked_zero(replay):
  obs, static = _observe(replay, DEFAULT)
  scenario, _ = replay
  assert obs.tokens.shape == (len(FRAMES), 188, 6)
  assert np.all(obs.tokens[~obs.mask] == 0)
  assert np.all(obs.types[~obs.mask] == TokenType.PADDING)
  assert np.all(obs.route[~obs.route_mask] == 0)
  tokens, _ = raw_tokens(obs, DEFAULT)
  tokens = np.asarray(tokens)
  kept = obs.mask
  assert np.all(np.abs(tokens[..., 0][kept]) <= 40)
  assert np.all(np.abs(tokens[..., 1][kept]) <= 10)
  # Normalised positions of every real token lie in [-1, 1].
  assert np.all(np.abs(obs.tokens[..., :2][kept]) <= 1)

  # Independent NumPy counts of what is in view, per frame.
  part = slots(DEFAULT)
  xy, yaw, sdc = _sdc_pose(scenario)
  log = scenario.log_trajectory
  for i, t in enumerate(FRAMES):
    def in_view(points):
      local = np.asarray(geometry.to_local_frame(points, xy[i], yaw[i]))
      return (np.abs(local[:, 0]) <= 40) & (np.abs(local[:, 1]) <= 10)
    road = static.road.valid & in_view(static.road.xy)
    assert obs.mask[i, part['road']].sum() == min(40, road.sum())
    objects = np.stack([log.x[:, t], log.y[:, t]], -1)
    others = log.valid[:, t] & (np.arange(len(objects)) != sdc)
    assert obs.mask[i, part['neighbours']].sum() == (others &
                                                     in_view(objects)).sum()
  assert obs.mask[:, part['road']].sum(-1).max() > 5  # not vacuous
  assert obs.mask[:, part['neighbours']].sum(-1).max() > 5
  assert obs.mask[:, part['ego']].all()

  # Road tokens are pieces of real road edges: every centre lies within the
  # RDP tolerance of the road-edge polylines (joined samples; WOMD samples
  # every ~0.5 m but has gaps of several metres).
  from cplanner_jax.tokenize import static as static_lib
  edges = shapely.MultiLineString(static_lib._road_polylines(
      scenario.roadgraph_points, latentdriver=False))
  centres = shapely.points(static.road.xy[static.road.valid])
  assert np.max(shapely.distance(edges, centres)) <= DEFAULT.rdp_epsilon


def test_default_tokens_nearest_first(replay):
  obs, _ = _observe(replay, DEFAULT)
  tokens, _ = raw_tokens(obs, DEFAULT)
  tokens = np.asarray(tokens)
  for name in ('road', 'route', 'neighbours'):
    part = slots(DEFAULT)[name]
    distance = np.hypot(tokens[:, part, 0], tokens[:, part, 1])
    mask = obs.mask[:, part]
    # Real tokens come first, then padding; distances never decrease.
    assert np.all(mask[:, 1:] <= mask[:, :-1]), name
    distance = np.where(mask, distance, 1e9)
    assert np.all(np.diff(distance, axis=-1)[mask[:, 1:]] >= -1e-4), name


def test_route_feature_follows_the_log(replay):
  obs, _ = _observe(replay, DEFAULT)
  route = obs.route * np.array([40, 40, np.pi])
  # Replaying the log, the ego sits on it: point 0 is the ego itself and
  # consecutive valid points are 2 m apart (chords of a gently curved log).
  valid = obs.route_mask
  assert valid[:, 0].all()
  np.testing.assert_allclose(route[:, 0], 0, atol=0.05)
  steps = np.hypot(*np.diff(route[..., :2], axis=1).transpose(2, 0, 1))
  both = valid[:, 1:] & valid[:, :-1]
  assert np.all(steps[both] <= 2.0 + 1e-3)
  assert np.all(steps[both] > 1.9)
  # Near the end of the log fewer points remain.
  assert valid[-1].sum() < valid[0].sum()


def test_latentdriver_layout_on_real_data(replay):
  obs, static = _observe(replay, LATENTDRIVER)
  scenario, _ = replay
  part = slots(LATENTDRIVER)
  np.testing.assert_array_equal(obs.types, obs.tokens[..., 0])
  assert np.all(obs.tokens[~obs.mask] == 0)
  objects = obs.types[:, part['objects']]
  sdc = int(scenario.sdc_index)
  assert np.all(objects[:, sdc] == LatentDriverType.EGO)
  assert np.all(np.isin(np.delete(objects, sdc, 1),
                        [LatentDriverType.PADDING, LatentDriverType.OBJECT]))
  for name in ('objects', 'road'):
    rows = obs.tokens[:, part[name]]
    real = obs.mask[:, part[name]]
    assert np.all(np.abs(rows[..., 1][real]) <= 40)
    assert np.all(np.abs(rows[..., 2][real]) <= 10)
  # The route is not cropped: its first stored rectangles at every frame.
  num_route = min(20, int(static.num_route_segments))
  route_types = obs.types[:, part['route']]
  assert np.all(route_types[:, :num_route] == LatentDriverType.ROUTE)
  assert np.all(route_types[:, num_route:] == LatentDriverType.PADDING)


def test_plot_runs(replay, tmp_path):
  import matplotlib
  matplotlib.use('Agg')
  import matplotlib.pyplot as plt
  from cplanner_jax.visualize.tokens import log_replay_state, plot_tokens
  scenario, _ = replay
  ax = plot_tokens(log_replay_state(scenario, 30),
                   build_static(scenario, DEFAULT), DEFAULT)
  obs, _ = _observe(replay, DEFAULT)
  assert len(ax.patches) == obs.mask[30 - 10].sum() + 1  # + the FOV box
  ax.figure.savefig(tmp_path / 'tokens.png')
  plt.close(ax.figure)


def test_scenario_proto_records(womd_scenario_path):
  """The same invariants on both real Scenario-proto records."""
  from cplanner_jax.visualize.tokens import log_replay_state
  scenario = read_first_scenario(womd_scenario_path)
  static = build_static(scenario, DEFAULT)
  state = log_replay_state(scenario)
  states = jax.vmap(lambda t: state.replace(timestep=t))(
      jnp.asarray([10, 50, 90]))
  obs = jax.tree.map(np.asarray, jax.jit(
      tokenize, static_argnames='config')(states, static, config=DEFAULT))
  assert np.all(obs.tokens[~obs.mask] == 0)
  assert np.all(np.abs(obs.tokens[..., :2][obs.mask]) <= 1)
  assert obs.mask[:, slots(DEFAULT)['ego']].all()
  assert obs.mask.sum() > 3 * 10


# In the log at frames 1-9, absent at the current frame (10), back from
# frame 41 to 75: the harness keeps it out when IDM drives it, but replays
# it as logged under log agents (its non-reactive evaluation).
_BACK_AT_41 = 83


def _harness_expert_states(scenario, agents_name):
  """States `[81]` at frames 10..90 of an expert rollout in the harness
  environment with `agents_name` agents."""
  from cplanner_jax.sim import agents, dynamics, env
  from cplanner_jax.sim.config import SimConfig
  config = SimConfig(environment='harness', agents=agents_name)
  policy = agents.make_expert_policy(dynamics.DeltaLocal())
  final = jax.jit(lambda s: env.rollout(
      s, policy=policy, params=None, rng=jax.random.key(0),
      config=config).final_state)(env.reset(scenario, config))
  return jax.vmap(lambda t: final.replace(timestep=t))(jnp.asarray(FRAMES))


def test_log_agents_replay_objects_entering_after_frame_10(replay):
  scenario, log_states = replay
  log_valid = np.asarray(scenario.log_trajectory.valid)
  k = _BACK_AT_41
  assert not log_valid[k, 10] and not log_valid[k, 40] and log_valid[k, 41]
  assert (~log_valid[:, 10] & log_valid[:, 11:].any(-1)).sum() > 10

  states = _harness_expert_states(scenario, 'log')
  sim_valid = np.asarray(states.sim_trajectory.valid[0])
  np.testing.assert_array_equal(sim_valid, log_valid)  # every object
  config = LATENTDRIVER
  static = build_static(scenario, config)
  observe = jax.jit(tokenize, static_argnames='config')
  obs = jax.tree.map(np.asarray, observe(states, static, config=config))
  replayed, _ = _observe(replay, config)
  # The LatentDriver layout's tokens of the closed loop are the log
  # replay's, every row at every step. The expert's DeltaLocal steps carry
  # float error only, but the ego's speed is its step over dt, not the
  # logged velocity: that one entry is left out.
  np.testing.assert_array_equal(obs.mask, replayed.mask)
  np.testing.assert_array_equal(obs.types, replayed.types)
  ego_speed = np.zeros(obs.tokens.shape[1:], bool)
  ego_speed[slots(config)['objects'].start + int(scenario.sdc_index), -1] = True
  np.testing.assert_allclose(obs.tokens[:, ~ego_speed],
                             replayed.tokens[:, ~ego_speed], atol=1e-3)
  # The object is in them (its own slot in this layout) once it is back.
  slot = slots(config)['objects'].start + k
  visible = obs.mask[:, slot]
  back = FRAMES >= 41
  assert not visible[~back].any() and visible[back].any()

  idm = _harness_expert_states(scenario, 'idm')
  idm_valid = np.asarray(idm.sim_trajectory.valid[0])
  assert not idm_valid[k, 11:].any()
  # No IDM-driven object enters: none invalid at frame 10 is valid later.
  assert not (~idm_valid[:, 10:11] & idm_valid[:, 11:]).any()
  idm_obs = jax.tree.map(np.asarray, observe(idm, static, config=config))
  assert not idm_obs.mask[:, slot].any()
