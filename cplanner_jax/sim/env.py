"""The closed-loop environment: reset, step and rollout (`docs/WAYMAX.md`).

All functions are pure and batch-agnostic: a `SimulatorState` with any
leading batch shape `...` (or none, inside a user's `jax.vmap`) goes in and
out. `config` (a hashable `SimConfig`) is static under `jax.jit`.

    state = env.reset(scenario, config)               # timestep 10
    out = env.rollout(state, policy=policy, params=params, rng=rng,
                      config=config, metrics_fn=metrics_fn)
    out.final_state.sim_trajectory                     # frames 0..90
    out.metrics                                        # [..., 81, ...]

Per-scenario static data for metrics or observations (road-edge indices,
road rectangles) enter through closures inside a vmapped function:

    jax.vmap(lambda s, idx: env.rollout(
        s, ..., metrics_fn=lambda st: my_metrics(st, idx)))(states, indices)
"""

from __future__ import annotations

from typing import Any, Callable, Optional

import chex
import jax
import jax.numpy as jnp
from flax import struct

from cplanner_jax.data import datatypes
from cplanner_jax.sim import agents
from cplanner_jax.sim import dynamics as dynamics_lib
from cplanner_jax.sim.config import SimConfig
from cplanner_jax.sim.dynamics import base
from cplanner_jax.sim.state import SimulatorState

Action = base.Action


@struct.dataclass
class RolloutOutput:
  """Attributes:

    final_state: the state at frame `10 + num_steps`.
    metrics: `metrics_fn` of the state before each step plus the final state,
      stacked on a new time axis after the batch dims (`[..., S + 1, ...]`,
      81 entries for a full episode), or None.
    ego_actions: the policy's actions, data `[..., S, D]`, valid
      `[..., S, 1]`, and their `info` with the same time axis.
  """

  final_state: SimulatorState
  metrics: Any
  ego_actions: Action


def reset(scenario: datatypes.Scenario,
          config: SimConfig = SimConfig()) -> SimulatorState:
  """The state at the current frame (10): sim = log for frames 0..10.

  Frames after 10 of the sim trajectory are invalid (-1, box sizes kept).
  `object_metadata.is_controlled` marks the SDC (the object the evaluated
  policy drives); `sim_agent_controlled` the objects `config.agents` drives.

  Args:
    scenario: `[...]` scenario(s), any batch shape.
    config: static.
  """
  datatypes.check_scenario(scenario)
  log = jax.tree.map(jnp.asarray, scenario.log_trajectory)
  metadata = jax.tree.map(jnp.asarray, scenario.object_metadata)
  t0 = datatypes.CURRENT_TIME_INDEX
  if log.num_timesteps <= t0 + config.num_steps:
    raise ValueError(
        f'scenario log_trajectory has {log.num_timesteps} frames; a rollout '
        f'of {config.num_steps} steps from frame {t0} needs '
        f'{t0 + config.num_steps + 1}')
  future = jnp.arange(log.num_timesteps) > t0
  hide = lambda a, fill: jnp.where(future, jnp.asarray(fill, a.dtype), a)
  sim = log.replace(
      x=hide(log.x, -1), y=hide(log.y, -1), z=hide(log.z, -1),
      vel_x=hide(log.vel_x, -1), vel_y=hide(log.vel_y, -1),
      yaw=hide(log.yaw, -1), valid=hide(log.valid, False),
      timestamp_micros=hide(log.timestamp_micros, -1))
  is_sdc = jnp.asarray(metadata.is_sdc, bool)
  controlled = agents.controlled_objects(log, metadata, config) & ~is_sdc
  return SimulatorState(
      sim_trajectory=sim,
      log_trajectory=log,
      log_traffic_light=jax.tree.map(jnp.asarray, scenario.log_traffic_light),
      object_metadata=metadata.replace(is_controlled=is_sdc),
      roadgraph_points=jax.tree.map(jnp.asarray, scenario.roadgraph_points),
      timestep=jnp.full(scenario.batch_shape, t0, jnp.int32),
      scenario_id=jnp.asarray(scenario.scenario_id),
      sim_agent_controlled=controlled)


def _sim_agent_controlled(state: SimulatorState, config: SimConfig):
  if state.sim_agent_controlled is not None:
    return state.sim_agent_controlled
  is_sdc = jnp.asarray(state.object_metadata.is_sdc, bool)
  return agents.controlled_objects(state.log_trajectory,
                                   state.object_metadata, config) & ~is_sdc


def _may_enter(controlled, config: SimConfig):
  """`apply_update`'s `allow_new_objects` under `config.new_objects_enter`:
  a static bool, or `[..., N]` bool where only the objects nobody drives
  (`~controlled`, the SDC and the sim agents' objects being controlled) may
  appear."""
  rule = config.new_objects_enter
  if rule == 'log_replayed':
    return ~controlled
  return rule == 'all'


def step(state: SimulatorState, ego_action: Action,
         config: SimConfig = SimConfig(), prepared: Any = None
         ) -> SimulatorState:
  """Advances one frame: the SDC by `config.dynamics` under `ego_action`,
  the sim agents' objects by `config.agents`, everything else by the log.

  Args:
    state: `[...]`.
    ego_action: data `[..., D]`, valid `[..., 1]` (D of the dynamics model).
    config: static.
    prepared: `agents.prepare(state.log_trajectory, config)`, to hoist the
      agents' static data out of a loop; None computes it here.

  Returns:
    The state at `timestep + 1`.
  """
  return _step(state, ego_action, config, prepared, state.timestep)


def _step(state: SimulatorState, ego_action: Action, config: SimConfig,
          prepared: Any, timestep) -> SimulatorState:
  """`step` reading frame `timestep`, which equals `state.timestep` but may
  be an unbatched scalar (a fast dynamic slice instead of a gather)."""
  model = dynamics_lib.get_dynamics(config.dynamics)
  ego_action = Action.create(ego_action.data, ego_action.valid)
  chex.assert_shape(ego_action.data, (*state.batch_shape, model.action_dim))
  current = base.materialize_frame(
      base.get_frame(state.sim_trajectory, timestep))
  proposed = agents.agents_update(current, state.log_trajectory, config,
                                  prepared)
  sdc = state.sdc_index
  ego_next = model.forward(ego_action, agents.select_object(current, sdc))
  is_sdc = jnp.arange(state.num_objects) == sdc[..., None]
  update = jax.tree.map(lambda e, p: jnp.where(is_sdc, e[..., None], p),
                        ego_next, proposed)
  controlled = is_sdc | _sim_agent_controlled(state, config)
  sim = base.apply_update(state.sim_trajectory, state.log_trajectory,
                          timestep, update, controlled,
                          _may_enter(controlled, config),
                          first_sim_frame=datatypes.CURRENT_TIME_INDEX)
  return state.replace(sim_trajectory=sim, timestep=state.timestep + 1)


def check_action(policy: Callable, action: Any, batch_shape, action_dim):
  """A policy's output must be an `Action` of data `[..., D]`: a clear error
  here beats a broadcast failure deep inside the dynamics."""
  name = getattr(policy, '__qualname__', None) or repr(policy)
  expected = (*batch_shape, action_dim)
  data = getattr(action, 'data', None)
  if data is None or not hasattr(data, 'shape'):
    raise TypeError(f'policy {name} returned {type(action).__name__}; '
                    f'expected an Action with data of shape {expected}')
  if tuple(data.shape) != expected:
    raise ValueError(f'policy {name} returned an action of shape '
                     f'{tuple(data.shape)}; expected {expected} (batch '
                     f'{tuple(batch_shape)}, {action_dim} action dims)')


def rollout(state: SimulatorState, *, policy: Callable[..., Action],
            params: Any, rng: jax.Array, config: SimConfig = SimConfig(),
            observation_fn: Optional[Callable[[SimulatorState], Any]] = None,
            metrics_fn: Optional[Callable[[SimulatorState], Any]] = None,
            start_timestep: Optional[int] = None) -> RolloutOutput:
  """`config.num_steps` closed-loop steps as one `lax.scan`.

  At each step: observation = observation_fn(state) (default: the state),
  action = policy(params, observation, step_rng), metrics_fn(state), then
  `step`. metrics_fn also sees the final state.

  Args:
    state: `[...]`, usually from `reset`.
    policy: `policy(params, observation, rng) -> Action` (data `[..., D]`,
      valid `[..., 1]`).
    params: passed to the policy unchanged.
    rng: a PRNG key, split into one key per step.
    config: static.
    observation_fn, metrics_fn: see above; called on the whole batch.
    start_timestep: the frame every state of the batch is at, when known
      statically (`datatypes.CURRENT_TIME_INDEX` right after `reset`): frames
      are then read and written by scalar index, which is faster on a batch
      (the states' `timestep` must equal it). None reads `state.timestep`.

  Returns:
    RolloutOutput.
  """
  if config.backend != 'jax':
    raise ValueError(
        f"env.rollout runs config.backend='jax', got {config.backend!r}; "
        'use cplanner_jax.sim.waymax_adapter.rollout for Waymax')
  observe = observation_fn or (lambda s: s)
  num_batch = len(state.batch_shape)
  # Only the simulated trajectory and the clock change during a rollout; the
  # rest of the state (log, roadgraph) is closed over, not carried.
  static = state
  prepared = agents.prepare(state.log_trajectory, config)
  action_dim = dynamics_lib.get_dynamics(config.dynamics).action_dim
  controlled = _sim_agent_controlled(state, config)
  static = static.replace(sim_agent_controlled=controlled)

  def body(carry, inputs):
    sim, timestep = carry
    step_rng, index = inputs
    current = static.replace(sim_trajectory=sim, timestep=timestep)
    action = policy(params, observe(current), step_rng)
    check_action(policy, action, state.batch_shape, action_dim)
    action = Action.create(action.data, action.valid,  # valid [..., 1]
                           getattr(action, 'info', None))
    metrics = metrics_fn(current) if metrics_fn is not None else None
    frame = timestep if start_timestep is None else start_timestep + index
    nxt = _step(current, action, config, prepared, frame)
    return (nxt.sim_trajectory, nxt.timestep), (metrics, action)

  keys = jax.random.split(rng, config.num_steps)
  indices = jnp.arange(config.num_steps, dtype=jnp.int32)
  (sim, timestep), (metrics, actions) = jax.lax.scan(
      body, (state.sim_trajectory, state.timestep), (keys, indices))
  final = static.replace(sim_trajectory=sim, timestep=timestep)
  time_after_batch = lambda a: jnp.moveaxis(a, 0, num_batch)
  if metrics_fn is not None:
    last = metrics_fn(final)
    metrics = jax.tree.map(
        lambda seq, end: time_after_batch(jnp.concatenate([seq, end[None]], 0)),
        metrics, last)
  return RolloutOutput(final_state=final, metrics=metrics,
                       ego_actions=jax.tree.map(time_after_batch, actions))
