"""Optional backend: run the same rollouts in real Waymax (`sim.backend=
'waymax'`).

Written from Waymax's public README and API documentation only (the
`waymax.datatypes`, `waymax.dynamics`, `waymax.agents`, `waymax.config` and
`waymax.env` pages), never from its code. Waymax is not installable from
PyPI (the name is squatted); install it from source where its licence
allows (`docs/waymax_backend.md`). Without it, every entry point raises
`WaymaxUnavailableError`.

Waymax runs only upstream's planning environment, so the adapter runs only
the settings in which that environment computes what `config` says, and
refuses the others (`check_supported`, `UnsupportedOnWaymaxError`) rather
than return another environment's numbers.

Our pytrees mirror Waymax's datatypes field for field (`docs/WAYMAX.md`), so the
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
from cplanner_jax.sim.dynamics import base as dynamics_base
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


class UnsupportedOnWaymaxError(ValueError):
  """Raised for a setting that real Waymax cannot run as `SimConfig` means
  it; the message names the setting and the alternative."""


_USE_JAX = "config.sim.backend='jax' runs it"


def check_supported(config: SimConfig) -> None:
  """Raises `UnsupportedOnWaymaxError` unless Waymax's planning environment
  computes exactly the rollout `config` describes. Needs no Waymax (the
  check comes before the import, so a bad setting fails the same way with
  or without it).

  What Waymax's `PlanningAgentEnvironment` does, per its public docs and as
  measured against this package's simulator on a real record: it applies
  its frame-0 overlap test (quirk included) to the sim agents' objects
  whatever mask it is given, and it keeps an object that `invalidate_on_end`
  removes valid at the (-1, -1) fill pose, where later steps project it back
  onto its log. Hence:

  * the 'harness' environment runs only with `agents='log'` (no sim agents:
    nothing to exclude or remove, and log-replayed objects enter as logged
    in both);
  * `agents='constant_velocity'` is refused: Waymax's constant-speed actor
    gives actions that its planning environment cannot merge with the
    SDC's (measured: a broadcasting error under DeltaLocal), and the
    frame-0 test would select other objects than ours;
  * `fix_frame0_overlap_quirk=True` and `invalidate_on_end=True` are refused
    with sim agents that they would affect;
  * IDM runs only with Waymax's default parameters (the keyword names of
    the others are not in its public docs).
  """
  if config.environment == 'harness' and config.agents != 'log':
    raise UnsupportedOnWaymaxError(
        f"config.sim.environment='harness' with config.sim.agents="
        f"{config.agents!r} cannot run on config.sim.backend='waymax': "
        "upstream Waymax's planning environment excludes objects whose "
        'frame-0 boxes overlap from its sim agents (the harness drives '
        'every non-SDC object) and keeps an agent that invalidate_on_end '
        f'removes valid, so it would compute another environment. '
        f"{_USE_JAX}; config.sim.environment='waymax' runs upstream's "
        "environment on Waymax; config.sim.agents='log' runs the harness's "
        'non-reactive setting on Waymax')
  if config.agents == 'log':
    return  # no sim agents: the frame-0 test and removal never apply
  if config.agents == 'constant_velocity':
    raise UnsupportedOnWaymaxError(
        "config.sim.agents='constant_velocity' cannot run on "
        "config.sim.backend='waymax': Waymax's planning environment cannot "
        "merge its constant-speed actor's actions with the SDC's, and its "
        'frame-0 overlap test would exclude objects this package drives. '
        f"{_USE_JAX}; config.sim.agents='idm' or 'log' run on Waymax")
  if config.fix_frame0_overlap_quirk:
    raise UnsupportedOnWaymaxError(
        "config.sim.fix_frame0_overlap_quirk=True cannot run on "
        "config.sim.backend='waymax': Waymax's planning environment always "
        f'applies its own frame-0 overlap test, quirk included. {_USE_JAX}; '
        'fix_frame0_overlap_quirk=False keeps the quirk on Waymax')
  if config.agents == 'idm' and config.removes_agents_at_route_end:
    raise UnsupportedOnWaymaxError(
        "config.sim.invalidate_on_end=True cannot run on config.sim.backend="
        "'waymax': Waymax keeps an agent it removes at its route's end valid "
        'at the (-1, -1) fill pose, and later steps bring it back. '
        f'{_USE_JAX}; invalidate_on_end=False (upstream\'s own setting) '
        'runs on Waymax')
  if config.agents == 'idm' and config.idm != IDMConfig():
    raise UnsupportedOnWaymaxError(
        "config.sim.backend='waymax' runs Waymax's IDM with its defaults; "
        f'config.sim.idm={config.idm} differs from them (its keyword names '
        f'for the others are not in its public docs). {_USE_JAX}')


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
  Waymax does not carry (scenario id, sim-agent mask).

  Invalid entries are filled with -1 (our data convention): Waymax leaves
  whatever its update wrote there (e.g. the log's pose of an object kept
  out after frame 10), which means nothing but would differ field by field.
  """
  trajectory = _copy(datatypes.Trajectory, waymax_state.sim_trajectory,
                     _TRAJECTORY_FIELDS)
  return like.replace(
      sim_trajectory=dynamics_base.mask_invalid(trajectory),
      timestep=jnp.asarray(waymax_state.timestep, jnp.int32))


def make_environment(config: SimConfig, sim_agent_controlled=None,
                     max_num_objects: int = (
                         datatypes.PaddingConfig.max_num_objects)):
  """Waymax's planning environment configured like `config`.

  The SDC is driven by the dynamics of `config.dynamics`; `config.agents`
  maps to Waymax's IDM route policy (`idm`) or no sim agents (`log`: the
  rest replays the log).

  Args:
    config: static; `check_supported` must accept it.
    sim_agent_controlled: `[N]` bool, the objects the sim agents drive: our
      `env.reset`'s selection, so both backends drive the same objects
      (Waymax still applies its own frame-0 test on top; `check_supported`
      admits only settings where that selects the same). None: every
      non-SDC object.

  Raises:
    UnsupportedOnWaymaxError: before Waymax is imported.
    WaymaxUnavailableError: Waymax is not importable.
  """
  check_supported(config)
  waymax = import_waymax()
  dynamics_model = getattr(waymax.dynamics,
                           _DYNAMICS_CLASSES[config.dynamics])()
  # Waymax's reset asserts that the state has `max_num_objects` objects; its
  # default (128) would reject scenarios padded to another size.
  env_config = dataclasses.replace(
      waymax.config.EnvironmentConfig(),
      max_num_objects=max_num_objects,
      init_steps=datatypes.CURRENT_TIME_INDEX + 1,
      # 'log_replayed' (the harness's rule) reaches here only with log
      # agents, where the one object it keeps out, the SDC, exists already.
      allow_new_objects_after_warmup=config.new_objects_enter != 'none',
      controlled_object=waymax.config.ObjectType.SDC)
  if sim_agent_controlled is None:
    controlled = lambda state: ~state.object_metadata.is_sdc
  else:
    controlled = lambda state: (jnp.asarray(sim_agent_controlled, bool) &
                             ~state.object_metadata.is_sdc)
  actors = ()
  if config.agents == 'idm':
    actors = (waymax.agents.IDMRoutePolicy(
        is_controlled_func=controlled,
        invalidate_on_end=config.removes_agents_at_route_end),)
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
      `env.rollout`; `check_supported` must accept `config`.

  Raises:
    UnsupportedOnWaymaxError: before Waymax is imported.
    WaymaxUnavailableError: Waymax is not importable.
  """
  check_supported(config)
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
