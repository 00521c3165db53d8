"""Optional backend: run the same rollouts in real Waymax (`sim.backend=
'waymax'`).

Written from Waymax's public README and API documentation only (the
`waymax.datatypes`, `waymax.dynamics`, `waymax.agents`, `waymax.config` and
`waymax.env` pages), never from its code. Waymax is not installable from
PyPI (the name is squatted); install it from source where its licence
allows. Without it, every entry point raises `WaymaxUnavailableError`.

Our pytrees mirror Waymax's datatypes field for field (`WAYMAX.md`), so the
conversion is a renaming; the policy interface stays ours: the policy sees
our `SimulatorState` (converted back at every step) and returns our
`Action`, which is handed to Waymax as its `Action(data, valid)`.
"""

from __future__ import annotations

import dataclasses
import importlib
from typing import Any, Callable

import jax
import jax.numpy as jnp

from cplanner_jax.data import datatypes
from cplanner_jax.sim import dynamics as dynamics_lib
from cplanner_jax.sim import env as sim_env
from cplanner_jax.sim.config import IDMConfig, SimConfig
from cplanner_jax.sim.state import SimulatorState

_TRAJECTORY_FIELDS = ('x', 'y', 'z', 'vel_x', 'vel_y', 'yaw', 'valid',
                      'timestamp_micros', 'length', 'width', 'height')
_METADATA_FIELDS = ('ids', 'object_types', 'is_sdc', 'is_modeled',
                    'is_valid', 'objects_of_interest', 'is_controlled')
_ROADGRAPH_FIELDS = ('x', 'y', 'z', 'dir_x', 'dir_y', 'dir_z', 'types',
                     'ids', 'valid')
_TRAFFIC_LIGHT_FIELDS = ('x', 'y', 'z', 'state', 'lane_ids', 'valid')
_DYNAMICS_CLASSES = {'delta_local': 'DeltaLocal', 'delta_global':
                     'DeltaGlobal', 'bicycle': 'InvertibleBicycleModel',
                     'state': 'StateDynamics'}


class WaymaxUnavailableError(ImportError):
  """Raised when `sim.backend='waymax'` is asked for without real Waymax."""


def import_waymax():
  """The real `waymax` package, or `WaymaxUnavailableError` saying why."""
  try:
    waymax = importlib.import_module('waymax')
    for sub in ('datatypes', 'dynamics', 'agents', 'config', 'env'):
      importlib.import_module(f'waymax.{sub}')
  except ImportError as error:
    raise WaymaxUnavailableError(
        "sim.backend='waymax' needs Waymax installed from source "
        '(github: waymo-research/waymax; the PyPI name is squatted): '
        f'{error}') from error
  return waymax


def available() -> bool:
  try:
    import_waymax()
  except WaymaxUnavailableError:
    return False
  return True


def _copy(cls, source, names, **extra):
  return cls(**{n: getattr(source, n) for n in names}, **extra)


def to_waymax_state(state: SimulatorState):
  """Our `SimulatorState` as `waymax.datatypes.SimulatorState`."""
  wd = import_waymax().datatypes
  return wd.SimulatorState(
      sim_trajectory=_copy(wd.Trajectory, state.sim_trajectory,
                           _TRAJECTORY_FIELDS),
      log_trajectory=_copy(wd.Trajectory, state.log_trajectory,
                           _TRAJECTORY_FIELDS),
      log_traffic_light=_copy(wd.TrafficLights, state.log_traffic_light,
                              _TRAFFIC_LIGHT_FIELDS),
      object_metadata=_copy(wd.ObjectMetadata, state.object_metadata,
                            _METADATA_FIELDS),
      timestep=jnp.asarray(state.timestep, jnp.int32),
      roadgraph_points=_copy(wd.RoadgraphPoints, state.roadgraph_points,
                             _ROADGRAPH_FIELDS))


def from_waymax_state(waymax_state, like: SimulatorState) -> SimulatorState:
  """A `waymax.datatypes.SimulatorState` as ours; `like` supplies the fields
  Waymax does not carry (scenario id, sim-agent mask)."""
  return like.replace(
      sim_trajectory=_copy(datatypes.Trajectory, waymax_state.sim_trajectory,
                           _TRAJECTORY_FIELDS),
      timestep=jnp.asarray(waymax_state.timestep, jnp.int32))


def make_environment(config: SimConfig, sim_agent_controlled=None,
                     max_num_objects: int = (
                         datatypes.PaddingConfig.max_num_objects)):
  """Waymax's planning environment configured like `config`.

  The SDC is driven by the dynamics of `config.dynamics`; `config.agents`
  maps to Waymax's IDM route policy (`idm`), constant-speed actor
  (`constant_velocity`) or no sim agents (`log`: the rest replays the log).

  Args:
    config: static.
    sim_agent_controlled: `[N]` bool, the objects the sim agents drive: our
      `env.reset`'s selection (frame-0 overlap rule, quirk or fix), so both
      backends drive the same objects. None: every non-SDC object.
  """
  waymax = import_waymax()
  dynamics_model = getattr(waymax.dynamics,
                           _DYNAMICS_CLASSES[config.dynamics])()
  # Waymax's reset asserts that the state has `max_num_objects` objects; its
  # default (128) would reject scenarios padded to another size.
  env_config = dataclasses.replace(
      waymax.config.EnvironmentConfig(),
      max_num_objects=max_num_objects,
      init_steps=datatypes.CURRENT_TIME_INDEX + 1,
      allow_new_objects_after_warmup=config.new_objects_enter,
      controlled_object=waymax.config.ObjectType.SDC)
  if sim_agent_controlled is None:
    controlled = lambda state: ~state.object_metadata.is_sdc
  else:
    controlled = lambda state: (jnp.asarray(sim_agent_controlled, bool) &
                             ~state.object_metadata.is_sdc)
  actors = ()
  if config.agents == 'idm':
    if config.idm != IDMConfig():
      # Waymax's defaults are ours (WAYMAX.md); its keyword names for the
      # other parameters are not in the public docs we may read.
      raise NotImplementedError(
          "sim.backend='waymax' runs Waymax's IDM with its defaults; "
          f'config.sim.idm={config.idm} differs from them')
    actors = (waymax.agents.IDMRoutePolicy(
        is_controlled_func=controlled,
        invalidate_on_end=config.removes_agents_at_route_end),)
  elif config.agents == 'constant_velocity':
    actors = (waymax.agents.create_constant_speed_actor(
        dynamics_model=dynamics_model, is_controlled_func=controlled),)
  return waymax.env.PlanningAgentEnvironment(
      dynamics_model=dynamics_model, config=env_config,
      sim_agent_actors=actors,
      sim_agent_params=tuple({} for _ in actors))


def rollout(scenario: datatypes.Scenario, *, policy: Callable[..., Any],
            params: Any, rng: jax.Array, config: SimConfig = SimConfig(),
            metrics_fn=None, observation_fn=None) -> sim_env.RolloutOutput:
  """`env.rollout` semantics, stepping Waymax's environment instead.

  Args:
    scenario: one unbatched scenario (vmap for batches).
    policy, params, rng, config, metrics_fn, observation_fn: as in
      `env.rollout`.
  """
  waymax = import_waymax()
  ours = sim_env.reset(scenario, config)
  environment = make_environment(config, ours.sim_agent_controlled,
                                 ours.num_objects)
  waymax_state = environment.reset(to_waymax_state(ours))
  action_dim = dynamics_lib.get_dynamics(config.dynamics).action_dim

  def body(carry, step_rng):
    current = from_waymax_state(carry, ours)
    observation = current if observation_fn is None else observation_fn(
        current)
    action = policy(params, observation, step_rng)
    sim_env.check_action(policy, action, ours.batch_shape, action_dim)
    action = sim_env.Action.create(action.data, action.valid)
    metrics = metrics_fn(current) if metrics_fn is not None else None
    nxt = environment.step(
        carry, waymax.datatypes.Action(data=action.data, valid=action.valid))
    return nxt, (metrics, action)

  keys = jax.random.split(rng, config.num_steps)
  final, (metrics, actions) = jax.lax.scan(body, waymax_state, keys)
  final_ours = from_waymax_state(final, ours)
  if metrics_fn is not None:
    last = metrics_fn(final_ours)
    metrics = jax.tree.map(lambda s, e: jnp.concatenate([s, e[None]], 0),
                           metrics, last)
  return sim_env.RolloutOutput(final_state=final_ours, metrics=metrics,
                               ego_actions=actions)
