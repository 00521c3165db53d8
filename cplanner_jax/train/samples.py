"""Training samples built inside the jitted train step.

    batch = make_samples(scenarios, rng, config)  # TrainingScenario [B]
    batch.observation  # Observation [B, F]: tokenized here, never stored
    batch.targets      # [B, F, H, 3] normalised expert steps
    batch.mask         # [B, F, H]

Each scenario gives F frames, drawn uniformly among the frames of
`frame_range` at which the SDC's next logged step exists. The state at a
frame is a log-replay `SimulatorState` (every object at its logged pose),
and the project's tokenizer turns it into the planner's observation, the
same function the closed-loop rollout calls.

Perturbation (`PerturbationConfig`, off by default): the ego's pose and
speed at the drawn frame are offset, then k in [0, max_correction_steps]
expert correction steps are replayed with the dynamics (each the DeltaLocal
step toward the ego's next logged pose, clipped to the action ranges) while
the other objects follow their log. The sample is the state reached, and its
first target is the correction from there: states off the log, labelled
with the way back (ChauffeurNet-style). The same code would take states
from the simulator instead of the log.
"""

from __future__ import annotations

import dataclasses

import chex
import jax
import jax.numpy as jnp
from flax import struct

from cplanner_jax import tokenize
from cplanner_jax.data import datatypes
from cplanner_jax.models import actions as actions_lib
from cplanner_jax.sim.dynamics import DeltaLocal
from cplanner_jax.sim.dynamics import base as dynamics_base
from cplanner_jax.sim.state import SimulatorState
from cplanner_jax.tokenize.config import TokenizerConfig
from cplanner_jax.tokenize.tokens import Observation
from cplanner_jax.train.dataset import TrainingScenario


@dataclasses.dataclass(frozen=True)
class PerturbationConfig:
  """Ego start perturbation (`config.data.perturbation`).

  Attributes:
    probability: fraction of samples perturbed (0 = off).
    max_lateral: uniform lateral offset bound, m.
    max_longitudinal: uniform longitudinal offset bound, m.
    max_yaw: uniform heading offset bound, rad.
    max_speed_scale: the ego's speed is scaled by U(1 - s, 1 + s).
    max_correction_steps: expert correction steps replayed before the
      sample is taken, drawn uniformly in [0, this].
  """

  probability: float = 0.0
  max_lateral: float = 1.0
  max_longitudinal: float = 1.0
  max_yaw: float = 0.15
  max_speed_scale: float = 0.3
  max_correction_steps: int = 5

  def __post_init__(self):
    if not 0.0 <= self.probability <= 1.0:
      raise ValueError(f'data.perturbation.probability={self.probability}: '
                       'expected in [0, 1]')
    if self.max_correction_steps < 0:
      raise ValueError('data.perturbation.max_correction_steps must be >= 0')


@dataclasses.dataclass(frozen=True)
class SampleConfig:
  """How samples are drawn (hashable: static under jit).

  Attributes:
    frames_per_scenario: F.
    frame_range: (first, last) frame a sample may be taken at (inclusive);
      the closed loop plans at frames 10 .. 89.
    tokenizer: the observation layout.
    action_space: horizon and normalisation of the targets.
    perturbation: off by default.
  """

  frames_per_scenario: int = 1
  frame_range: tuple[int, int] = (datatypes.CURRENT_TIME_INDEX,
                                  datatypes.NUM_FRAMES - 2)
  tokenizer: TokenizerConfig = TokenizerConfig()
  action_space: actions_lib.ActionSpace = actions_lib.ActionSpace()
  perturbation: PerturbationConfig = PerturbationConfig()

  def __post_init__(self):
    if self.frames_per_scenario < 1:
      raise ValueError('data.frames_per_scenario must be >= 1')
    lo, hi = self.frame_range
    if not 0 <= lo <= hi < datatypes.NUM_FRAMES - 1:
      raise ValueError(f'data.frame_range={self.frame_range}: expected 0 <= '
                       f'first <= last < {datatypes.NUM_FRAMES - 1}')


@struct.dataclass
class Samples:
  """Attributes:

    observation: `Observation [B, F]`.
    targets: `[B, F, H, 3]` normalised (clipped to [-1, 1]).
    mask: `[B, F, H]` bool, False where the target does not exist.
    frames: `[B, F]` int32, the frame each sample was drawn at.
    perturbed: `[B, F]` bool.
  """

  observation: Observation
  targets: jax.Array
  mask: jax.Array
  frames: jax.Array
  perturbed: jax.Array


def log_replay_state(scenario: TrainingScenario, timestep) -> SimulatorState:
  """The simulator's state at `timestep` (unbatched scenario) when the ego
  follows its log under DeltaLocal and every other object replays its log.

  Poses are the log's. The ego's velocity after the closed loop's first
  frame is what DeltaLocal gives it, its last logged displacement over one
  step (the environment's expert sees the same), not the logged velocity:
  a planner is trained on the speeds it will observe in closed loop.
  """
  log = scenario.log_trajectory
  t = jnp.asarray(timestep, jnp.int32)
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  previous = jnp.maximum(t - 1, 0)
  dt = dynamics_base.DT
  driven = t > datatypes.CURRENT_TIME_INDEX
  vel_x = jnp.where(driven, (log.x[sdc, t] - log.x[sdc, previous]) / dt,
                    log.vel_x[sdc, t])
  vel_y = jnp.where(driven, (log.y[sdc, t] - log.y[sdc, previous]) / dt,
                    log.vel_y[sdc, t])
  sim = log.replace(vel_x=log.vel_x.at[sdc, t].set(vel_x),
                    vel_y=log.vel_y.at[sdc, t].set(vel_y))
  return SimulatorState(
      sim_trajectory=sim, log_trajectory=log, log_traffic_light=None,
      object_metadata=scenario.object_metadata, roadgraph_points=None,
      timestep=t, scenario_id=scenario.scenario_id)


def _sdc_frames(log: datatypes.Trajectory, sdc) -> datatypes.Trajectory:
  """The SDC's row, fields `[T]` (unbatched)."""
  return jax.tree.map(lambda a: a[sdc], log)


def _frame(traj: datatypes.Trajectory, t) -> datatypes.Trajectory:
  return jax.tree.map(lambda a: a[..., t], traj)


def _with_ego(state: SimulatorState, sdc, ego: datatypes.Trajectory
              ) -> SimulatorState:
  """`state` with the SDC's current frame replaced by `ego` (scalars)."""
  t = state.timestep
  sim = jax.tree.map(lambda a, v: a.at[sdc, t].set(v.astype(a.dtype)),
                     state.sim_trajectory, ego)
  return state.replace(sim_trajectory=sim)


def _offset_pose(pose: datatypes.Trajectory, longitudinal, lateral, yaw
                 ) -> datatypes.Trajectory:
  """`pose` (one frame, scalars) moved in its own frame: `longitudinal`
  metres ahead, `lateral` metres to the left, turned by `yaw` radians."""
  c, s = jnp.cos(pose.yaw), jnp.sin(pose.yaw)
  return pose.replace(x=pose.x + c * longitudinal - s * lateral,
                      y=pose.y + s * longitudinal + c * lateral,
                      yaw=datatypes.wrap_yaw(pose.yaw + yaw))


def offset_log_state(scenario: TrainingScenario, timestep, longitudinal,
                     lateral, yaw, config: SampleConfig):
  """(state, raw expert step `[3]`): the log-replay state at `timestep`
  (unbatched scenario) with the SDC's pose offset in its own frame (the
  speed kept), and the expert's way back from there, the step toward the
  SDC's next logged pose clipped to the action ranges. A perturbed sample
  without its correction steps: what a diagnostic of a trained planner's
  reaction to a drift feeds it."""
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  log_sdc = _sdc_frames(scenario.log_trajectory, sdc)
  t = jnp.asarray(timestep, jnp.int32)
  state = log_replay_state(scenario, t)
  ego = _offset_pose(_frame(_sdc_frames(state.sim_trajectory, sdc), t),
                     longitudinal, lateral, yaw)
  first = _correction(ego, _frame(log_sdc, t + 1), config.action_space,
                      DeltaLocal())
  return _with_ego(state, sdc, ego), first


def _correction(ego, target, space: actions_lib.ActionSpace,
                dynamics: DeltaLocal):
  """The expert's way back: the step toward `target`, clipped to the
  action ranges (`[3]` raw)."""
  step = dynamics.inverse(ego, target).data
  return jnp.clip(step, jnp.asarray(space.low), jnp.asarray(space.high))


def _perturbed_sample(scenario: TrainingScenario, t0, rng,
                      config: SampleConfig):
  """(state at t0 + k, raw first target [3], k) after a perturbation and k
  correction steps (unbatched scenario)."""
  p = config.perturbation
  space = config.action_space
  dynamics = DeltaLocal()
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  log_sdc = _sdc_frames(scenario.log_trajectory, sdc)
  k_lat, k_lon, k_yaw, k_speed, k_steps = jax.random.split(rng, 5)
  u = lambda key, bound: jax.random.uniform(key, (), jnp.float32, -bound,
                                            bound)
  start = _frame(log_sdc, t0)
  lon, lat = u(k_lon, p.max_longitudinal), u(k_lat, p.max_lateral)
  scale = 1.0 + u(k_speed, p.max_speed_scale)
  ego = _offset_pose(start, lon, lat, u(k_yaw, p.max_yaw)).replace(
      vel_x=start.vel_x * scale, vel_y=start.vel_y * scale)
  last = config.frame_range[1]
  steps = jax.random.randint(k_steps, (), 0, p.max_correction_steps + 1)
  steps = jnp.minimum(steps, last - t0)

  def correct(i, ego):
    t = t0 + i
    step = _correction(ego, _frame(log_sdc, t + 1), space, dynamics)
    action = dynamics_base.Action(data=step, valid=jnp.ones((1,), bool))
    moved = dynamics.forward(action, ego)
    return jax.tree.map(lambda new, old: jnp.where(i < steps, new, old),
                        moved, ego)

  ego = jax.lax.fori_loop(0, p.max_correction_steps, correct, ego)
  t = t0 + steps
  first = _correction(ego, _frame(log_sdc, t + 1), space, dynamics)
  state = _with_ego(log_replay_state(scenario, t), sdc, ego)
  return state, first, t


def _draw_frames(scenario: TrainingScenario, rng, config: SampleConfig):
  """`[F]` frames with a logged next SDC step (unbatched scenario)."""
  log = scenario.log_trajectory
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  valid = log.valid[sdc]
  frames = jnp.arange(log.num_timesteps)
  lo, hi = config.frame_range
  ok = (frames >= lo) & (frames <= hi) & valid & jnp.roll(valid, -1)
  ok = ok & (frames < log.num_timesteps - 1)
  logits = jnp.where(ok, 0.0, -jnp.inf)
  # A scenario without any usable frame samples frame lo; its targets are
  # masked by `expert_action_targets`.
  logits = jnp.where(ok.any(), logits, jnp.where(frames == lo, 0.0, -jnp.inf))
  return jax.random.categorical(rng, logits,
                                shape=(config.frames_per_scenario,))


def _one_sample(scenario: TrainingScenario, t, rng, config: SampleConfig):
  """(observation, normalised targets [H, 3], mask [H], frame, perturbed)."""
  space = config.action_space
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  k_on, k_pert = jax.random.split(rng)
  log_state = log_replay_state(scenario, t)
  if config.perturbation.probability > 0:
    perturbed = (jax.random.uniform(k_on) <
                 config.perturbation.probability)
    p_state, p_first, p_t = _perturbed_sample(scenario, t, k_pert, config)
    state = jax.tree.map(lambda a, b: jnp.where(perturbed, a, b), p_state,
                         log_state)
    t = jnp.where(perturbed, p_t, t)
    state = state.replace(timestep=t)
  else:
    state, perturbed = log_state, jnp.bool_(False)
  targets, mask = actions_lib.expert_action_targets(
      scenario.log_trajectory, sdc, t, space.horizon)
  if config.perturbation.probability > 0:
    targets = targets.at[0].set(jnp.where(perturbed, p_first, targets[0]))
  observation = tokenize.tokenize(state, scenario.static, config.tokenizer)
  normalized = actions_lib.normalize(targets, space, clip=True)
  return observation, normalized, mask, t, perturbed


def make_samples(scenarios: TrainingScenario, rng: jax.Array,
                 config: SampleConfig) -> Samples:
  """F samples from each of `scenarios [B]` (jittable; `config` static)."""
  batch = scenarios.batch_shape
  chex.assert_rank(scenarios.object_metadata.is_sdc, 2)
  keys = jax.random.split(rng, batch[0])

  def per_scenario(scenario, key):
    k_frames, k_samples = jax.random.split(key)
    frames = _draw_frames(scenario, k_frames, config)
    sample_keys = jax.random.split(k_samples, config.frames_per_scenario)
    one = lambda t, key: _one_sample(scenario, t, key, config)
    return jax.vmap(one)(frames, sample_keys)

  observation, targets, mask, frames, perturbed = jax.vmap(per_scenario)(
      scenarios, keys)
  f, h = config.frames_per_scenario, config.action_space.horizon
  chex.assert_shape(targets, (*batch, f, h, actions_lib.ACTION_DIM))
  chex.assert_shape(mask, (*batch, f, h))
  return Samples(observation=observation, targets=targets, mask=mask,
                 frames=frames, perturbed=perturbed)
