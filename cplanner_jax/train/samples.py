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

States off the log, labelled with the way back (ChauffeurNet-style; both
off by default, `probability 0` and `aggregation.frames 0` give the plain
log-replay samples):
* Perturbation (`PerturbationConfig`): from the logged state
  `drift_steps` frames before the drawn frame, the ego drives that many
  steps of its logged DeltaLocal action plus a constant bias (a speed scale,
  a lateral and a yaw drift per step), each step clipped to the action
  ranges and applied by the simulator (`sim.env.step`, the other objects on
  their log). The pose reached is one the ego's own dynamics reach, its
  velocity the displacement of its last step, as in closed loop. Then
  k in [0, max_correction_steps] expert correction steps are driven, and
  the sample is the state reached.
* Aggregation (`AggregationConfig`, DAgger-style): the first
  `aggregation.frames` of each scenario's frames start `rollout_steps`
  frames earlier on the log and are driven there by the policy being
  trained (its EMA or current parameters, passed to `make_samples`), inside
  the graph; the sample is the state the policy reached. With
  `perturbed_starts`, the perturbation's drift (not its correction steps)
  moves where those rollouts start, with its probability.
Both are labelled by `correction_targets`: the expert aims each step at
the logged pose one step on, offset by (1 - 1 / correction_steps) of the
ego's present offset from the log (in the log's frame, yaw included), and
the step is clipped to the action ranges. The offset shrinks geometrically
(the labels return to the log over about `correction_steps` steps, never in
one jump), and the H targets chain those steps from the sample's pose.
"""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Callable

import chex
import jax
import jax.numpy as jnp
from flax import struct

from cplanner_jax import tokenize
from cplanner_jax.data import datatypes
from cplanner_jax.models import actions as actions_lib
from cplanner_jax.sim import env
from cplanner_jax.sim.config import SimConfig
from cplanner_jax.sim.dynamics import DeltaLocal
from cplanner_jax.sim.dynamics import base as dynamics_base
from cplanner_jax.sim.state import SimulatorState
from cplanner_jax.tokenize.config import TokenizerConfig
from cplanner_jax.tokenize.tokens import Observation

if TYPE_CHECKING:
  # For the annotations only: `dataset` loads TFDS, and the training
  # configs import this module for `SampleConfig`'s defaults.
  from cplanner_jax.train.dataset import TrainingScenario


@dataclasses.dataclass(frozen=True)
class PerturbationConfig:
  """Ego start perturbation (`config.data.perturbation`).

  The drift adds, to each of `drift_steps` logged DeltaLocal steps, dx x
  (s - 1) and a lateral and yaw bias of (lateral, yaw) / drift_steps, plus
  longitudinal / drift_steps to dx: without clipping and rotation the pose
  reached is about (longitudinal, lateral, yaw) off the log (more laterally
  when the yaw drift turns the later steps).

  Attributes:
    probability: fraction of samples perturbed (0 = off).
    max_lateral: uniform bound of the lateral drift, m.
    max_longitudinal: uniform bound of the longitudinal drift, m.
    max_yaw: uniform bound of the heading drift, rad.
    max_speed_scale: the drift's dx is scaled by s ~ U(1 - this, 1 + this).
    max_correction_steps: expert correction steps driven after the drift,
      before the sample is taken, drawn uniformly in [0, this].
    drift_steps: steps the biased drift lasts (<= `frame_range[0]`: it
      starts that many frames before the drawn frame).
    stall_probability: fraction of the perturbed samples whose drift is a
      stall instead: the ego holds its pose for the `drift_steps` frames
      while its log drives on, so it starts at rest behind the log and the
      correction labels pull it away. The speed scale of a drift cannot
      bring a moving ego to rest, and log replay never shows an ego at
      rest where its log moves: the state in which a planner that copies
      its own speed never starts again (docs/training_recipe.md, "Stalls").
  """

  probability: float = 0.0
  max_lateral: float = 1.0
  max_longitudinal: float = 1.0
  max_yaw: float = 0.15
  max_speed_scale: float = 0.3
  max_correction_steps: int = 5
  drift_steps: int = 5
  stall_probability: float = 0.0

  def __post_init__(self):
    if not 0.0 <= self.probability <= 1.0:
      raise ValueError(f'data.perturbation.probability={self.probability}: '
                       'expected in [0, 1]')
    if not 0.0 <= self.stall_probability <= 1.0:
      raise ValueError('data.perturbation.stall_probability='
                       f'{self.stall_probability}: expected in [0, 1]')
    if self.max_correction_steps < 0:
      raise ValueError('data.perturbation.max_correction_steps must be >= 0')
    if self.drift_steps < 1:
      raise ValueError('data.perturbation.drift_steps must be >= 1')


AGGREGATION_PARAMS = ('ema', 'current')


@dataclasses.dataclass(frozen=True)
class AggregationConfig:
  """Closed-loop aggregation (`config.data.aggregation`), DAgger-style.

  Attributes:
    frames: of each scenario's `frames_per_scenario` frames, the first this
      many are states the policy reached (0 = off). A static count, so the
      rollouts cost only what they add.
    rollout_steps: steps the policy drives from the log before the sample
      (<= `frame_range[0]`).
    params: 'ema' (the weights validation evaluates) or 'current'.
    perturbed_starts: with `data.perturbation`'s probability, a rollout
      starts from the pose its biased drift reaches instead of the log's
      (the drift ends where the rollout begins; no expert correction steps:
      the policy drives the way back, and the state it reaches is
      labelled). Without it, under the default one aggregated frame per
      scenario, the perturbation draws no sample at all.
  """

  frames: int = 0
  rollout_steps: int = 5
  params: str = 'ema'
  perturbed_starts: bool = False

  def __post_init__(self):
    if self.frames < 0:
      raise ValueError(f'data.aggregation.frames={self.frames}: expected '
                       '>= 0')
    if self.rollout_steps < 1:
      raise ValueError(f'data.aggregation.rollout_steps='
                       f'{self.rollout_steps}: expected >= 1')
    if self.params not in AGGREGATION_PARAMS:
      raise ValueError(f'data.aggregation.params={self.params!r}: expected '
                       f'one of {AGGREGATION_PARAMS}')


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
    aggregation: off by default.
    correction_steps: r of `correction_targets`: each expert step removes
      1 / r of the ego's offset from the log.
    correction_max_accel: m/s^2; the correction labels change the ego's
      speed by at most this (0 = off; `correction_step`).
    at_rest_weight: the loss weight of a sample whose SDC's log is at rest
      at its frame (its next logged step below `AT_REST_STEP`), 1 = the
      others' (`Samples.weight`).
  """

  frames_per_scenario: int = 1
  frame_range: tuple[int, int] = (datatypes.CURRENT_TIME_INDEX,
                                  datatypes.NUM_FRAMES - 2)
  tokenizer: TokenizerConfig = TokenizerConfig()
  action_space: actions_lib.ActionSpace = actions_lib.ActionSpace()
  perturbation: PerturbationConfig = PerturbationConfig()
  aggregation: AggregationConfig = AggregationConfig()
  correction_steps: int = 10
  correction_max_accel: float = 0.0
  at_rest_weight: float = 1.0

  def __post_init__(self):
    if self.frames_per_scenario < 1:
      raise ValueError('data.frames_per_scenario must be >= 1')
    lo, hi = self.frame_range
    if not 0 <= lo <= hi < datatypes.NUM_FRAMES - 1:
      raise ValueError(f'data.frame_range={self.frame_range}: expected 0 <= '
                       f'first <= last < {datatypes.NUM_FRAMES - 1}')
    if self.correction_steps < 1:
      raise ValueError(f'data.correction_steps={self.correction_steps}: '
                       'expected >= 1')
    if self.at_rest_weight <= 0:
      raise ValueError(f'data.at_rest_weight={self.at_rest_weight}: '
                       'expected > 0')
    if self.correction_max_accel < 0:
      raise ValueError('data.correction_max_accel='
                       f'{self.correction_max_accel}: expected >= 0 (0 = off)')
    if self.perturbation.probability > 0 and (
        self.perturbation.drift_steps > lo):
      raise ValueError(f'data.perturbation.drift_steps='
                       f'{self.perturbation.drift_steps} must be <= '
                       f'data.frame_range[0]={lo} (the drift starts on the '
                       'log that many frames before the drawn frame)')
    if self.aggregation.frames:
      if self.aggregation.frames > self.frames_per_scenario:
        raise ValueError(f'data.aggregation.frames={self.aggregation.frames}'
                         ' must be <= data.frames_per_scenario='
                         f'{self.frames_per_scenario}')
      if self.aggregation.rollout_steps > lo:
        raise ValueError(f'data.aggregation.rollout_steps='
                         f'{self.aggregation.rollout_steps} must be <= '
                         f'data.frame_range[0]={lo}')
    if self.aggregation.perturbed_starts:
      if not self.aggregation.frames or self.perturbation.probability == 0:
        raise ValueError('data.aggregation.perturbed_starts needs '
                         'data.aggregation.frames > 0 and '
                         'data.perturbation.probability > 0 (got '
                         f'{self.aggregation.frames} and '
                         f'{self.perturbation.probability})')
      reach = self.aggregation.rollout_steps + self.perturbation.drift_steps
      if reach > lo:
        raise ValueError('data.aggregation.perturbed_starts: '
                         'data.aggregation.rollout_steps + '
                         f'data.perturbation.drift_steps = {reach} must be '
                         f'<= data.frame_range[0]={lo} (the drift starts '
                         'that many frames before the drawn frame)')


@struct.dataclass
class Samples:
  """Attributes:

    observation: `Observation [B, F]`.
    targets: `[B, F, H, 3]` normalised (clipped to [-1, 1]).
    mask: `[B, F, H]` bool, False where the target does not exist.
    frames: `[B, F]` int32, the frame each sample was drawn at.
    perturbed: `[B, F]` bool.
    aggregated: `[B, F]` bool, a state the policy reached.
    weight: `[B, F]` float32, the sample's loss weight (`at_rest_weight`
      where the SDC's log is at rest at the frame, else 1).
  """

  observation: Observation
  targets: jax.Array
  mask: jax.Array
  frames: jax.Array
  perturbed: jax.Array
  aggregated: jax.Array
  weight: jax.Array


# m per step (0.1 m/s): a logged next step below it is the log at rest.
AT_REST_STEP = 0.01


# A policy of the aggregation: `policy(observation, rng) -> raw DeltaLocal
# step [3]` for one unbatched observation (the trained planner's weights
# closed over).
Policy = Callable[[Observation, jax.Array], jax.Array]

# The ego drives, the other objects replay their log and enter as the log
# has them (what `log_replay_state` shows at every frame).
_DRIVE_SIM = SimConfig(agents='log', allow_new_objects=True)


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


def _ego(state: SimulatorState) -> datatypes.Trajectory:
  """The SDC's current state (scalar fields; unbatched state)."""
  return _frame(_sdc_frames(state.sim_trajectory, state.sdc_index),
                state.timestep)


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
  speed kept), and the expert's full way back from there: the step to the
  SDC's next logged pose, clipped to the action ranges
  (`correction_step` with one step). Not a training sample (those drift
  through the dynamics): what a diagnostic of a trained planner's reaction
  to an offset feeds it."""
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  log_sdc = _sdc_frames(scenario.log_trajectory, sdc)
  t = jnp.asarray(timestep, jnp.int32)
  state = log_replay_state(scenario, t)
  ego = _offset_pose(_frame(_sdc_frames(state.sim_trajectory, sdc), t),
                     longitudinal, lateral, yaw)
  first = correction_step(ego, log_sdc, t, config.action_space, 1)
  return _with_ego(state, sdc, ego), first


def _clip(step, space: actions_lib.ActionSpace):
  return jnp.clip(step, jnp.asarray(space.low), jnp.asarray(space.high))


def correction_step(ego: datatypes.Trajectory, log_sdc: datatypes.Trajectory,
                    t, space: actions_lib.ActionSpace, correction_steps: int,
                    max_accel: float = 0.0) -> jax.Array:
  """The expert's step `[3]` (raw DeltaLocal) from `ego` (scalar fields) at
  frame t back toward the SDC's log (`log_sdc`, fields `[T]`).

  The ego's offset from the logged pose at t, in that pose's frame
  (longitudinal, lateral, yaw), shrinks by 1 / `correction_steps`: the
  target is the logged pose at t + 1 carrying the rest of the offset. On
  the log the step is the log's own. Clipped to the action ranges, and with
  `max_accel` (m/s^2, 0 = off) dx to within max_accel dt^2 of the ego's
  own last step (its speed x dt): DeltaLocal has no inertia, so without it
  the label does not depend on the ego's speed at all.
  """
  last = log_sdc.x.shape[-1] - 1
  here = _frame(log_sdc, jnp.minimum(t, last))
  there = _frame(log_sdc, jnp.minimum(t + 1, last))
  keep = 1.0 - 1.0 / correction_steps
  offset = jnp.stack([ego.x - here.x, ego.y - here.y])
  c, s = jnp.cos(here.yaw), jnp.sin(here.yaw)
  lon, lat = c * offset[0] + s * offset[1], -s * offset[0] + c * offset[1]
  dyaw = datatypes.wrap_yaw(ego.yaw - here.yaw)
  c, s = jnp.cos(there.yaw), jnp.sin(there.yaw)
  target = there.replace(
      x=there.x + keep * (c * lon - s * lat),
      y=there.y + keep * (s * lon + c * lat),
      yaw=datatypes.wrap_yaw(there.yaw + keep * dyaw))
  step = _clip(DeltaLocal().inverse(ego, target).data, space)
  if not max_accel:
    return step
  dt = DeltaLocal().dt
  moved = jnp.hypot(ego.vel_x, ego.vel_y) * dt
  reach = max_accel * dt * dt
  dx = jnp.clip(step[0], moved - reach, moved + reach)
  return _clip(step.at[0].set(dx), space)


def correction_targets(ego: datatypes.Trajectory,
                       log_sdc: datatypes.Trajectory, t,
                       space: actions_lib.ActionSpace,
                       correction_steps: int,
                       max_accel: float = 0.0) -> jax.Array:
  """`[H, 3]` raw: H chained `correction_step`s from `ego` at frame t (each
  from the pose the previous one reaches under DeltaLocal)."""

  def one(ego, k):
    step = correction_step(ego, log_sdc, t + k, space, correction_steps,
                           max_accel)
    moved = DeltaLocal().forward(
        dynamics_base.Action(data=step, valid=jnp.ones((1,), bool)), ego)
    return moved, step

  _, steps = jax.lax.scan(one, ego, jnp.arange(space.horizon))
  return steps


def _drive(state: SimulatorState, num_steps: int, action_fn) -> SimulatorState:
  """`num_steps` simulator steps (`env.step`; the ego by DeltaLocal under
  `action_fn(state, i) -> raw step [3]`, the rest by the log)."""

  def body(i, state):
    action = dynamics_base.Action.create(action_fn(state, i))
    return env.step(state, action, _DRIVE_SIM)

  return jax.lax.fori_loop(0, num_steps, body, state)


def _log_valid_since(scenario: TrainingScenario, t0, num_steps: int):
  """[] bool: the SDC's log is valid at every frame t0 - num_steps .. t0."""
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  window = jax.lax.dynamic_slice_in_dim(scenario.log_trajectory.valid[sdc],
                                        t0 - num_steps, num_steps + 1)
  return jnp.all(window)


def _drifted_state(scenario: TrainingScenario, t0, rng,
                   config: SampleConfig) -> SimulatorState:
  """The state at t0 after the biased drift of `drift_steps` from the log
  (unbatched scenario)."""
  p = config.perturbation
  space = config.action_space
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  k_lat, k_lon, k_yaw, k_speed, _ = jax.random.split(rng, 5)
  u = lambda key, bound: jax.random.uniform(key, (), jnp.float32, -bound,
                                            bound)
  m = p.drift_steps
  bias = jnp.stack([u(k_lon, p.max_longitudinal), u(k_lat, p.max_lateral),
                    u(k_yaw, p.max_yaw)]) / m
  scale = jnp.stack([1.0 + u(k_speed, p.max_speed_scale), 1.0, 1.0])
  logged, _ = actions_lib.expert_action_targets(
      scenario.log_trajectory, sdc, t0 - m, m)  # [m, 3]
  # Its own key (not a sixth split): with no stalls the drift draws what it
  # drew before the option existed.
  stalled = jax.random.uniform(jax.random.fold_in(rng, 1)) < (
      p.stall_probability)

  def drift(state, i):
    del state
    step = _clip(logged[i] * scale + bias, space)
    return jnp.where(stalled, jnp.zeros_like(step), step)

  return _drive(log_replay_state(scenario, t0 - m), m, drift)


def _perturbed_state(scenario: TrainingScenario, t0, rng,
                     config: SampleConfig) -> SimulatorState:
  """The state at t0 + k after the biased drift into t0 and k correction
  steps (unbatched scenario)."""
  p = config.perturbation
  space = config.action_space
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  log_sdc = _sdc_frames(scenario.log_trajectory, sdc)
  # The drift's split, so that its last key draws k as before the split.
  k_steps = jax.random.split(rng, 5)[4]
  state = _drifted_state(scenario, t0, rng, config)
  last = config.frame_range[1]
  steps = jax.random.randint(k_steps, (), 0, p.max_correction_steps + 1)
  steps = jnp.minimum(steps, last - t0)

  def correct(i, state):
    step = correction_step(_ego(state), log_sdc, state.timestep, space,
                           config.correction_steps,
                           config.correction_max_accel)
    moved = env.step(state, dynamics_base.Action.create(step), _DRIVE_SIM)
    # Past `steps` the state stays where the correction left it.
    return jax.tree.map(lambda new, old: jnp.where(i < steps, new, old),
                        moved, state)

  return jax.lax.fori_loop(0, p.max_correction_steps, correct, state)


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


def _labelled(scenario: TrainingScenario, state: SimulatorState, t, off_log,
              config: SampleConfig):
  """(observation, normalised targets [H, 3], mask [H]) of `state` at t:
  the log's steps on the log, the expert's correction where `off_log`."""
  space = config.action_space
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  targets, mask = actions_lib.expert_action_targets(
      scenario.log_trajectory, sdc, t, space.horizon)
  corrected = correction_targets(
      _ego(state), _sdc_frames(scenario.log_trajectory, sdc), t, space,
      config.correction_steps,
      config.correction_max_accel)
  targets = jnp.where(off_log & mask[:, None], corrected, targets)
  observation = tokenize.tokenize(state, scenario.static, config.tokenizer)
  return observation, _encoded(targets, observation, config), mask


def _encoded(targets: jax.Array, observation: Observation,
             config: SampleConfig) -> jax.Array:
  """Raw targets `[H, 3]` -> normalised, relative to the ego's speed as
  `observation` shows it when the action space is a residual one."""
  return actions_lib.normalize(
      targets, config.action_space, clip=True,
      ego_speed=tokenize.ego_speed(observation, config.tokenizer))


def _one_sample(scenario: TrainingScenario, t, rng, config: SampleConfig):
  """(observation, normalised targets [H, 3], mask [H], frame, perturbed,
  aggregated)."""
  space = config.action_space
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  k_on, k_pert = jax.random.split(rng)
  log_state = log_replay_state(scenario, t)
  if config.perturbation.probability == 0:
    # Today's log-replay sample, key for key.
    targets, mask = actions_lib.expert_action_targets(
        scenario.log_trajectory, sdc, t, space.horizon)
    observation = tokenize.tokenize(log_state, scenario.static,
                                    config.tokenizer)
    normalized = _encoded(targets, observation, config)
    return (observation, normalized, mask, t, jnp.bool_(False),
            jnp.bool_(False))
  perturbed = (jax.random.uniform(k_on) < config.perturbation.probability)
  perturbed = perturbed & _log_valid_since(scenario, t,
                                           config.perturbation.drift_steps)
  p_state = _perturbed_state(scenario, t, k_pert, config)
  state = jax.tree.map(lambda a, b: jnp.where(perturbed, a, b), p_state,
                       log_state)
  t = state.timestep
  observation, normalized, mask = _labelled(scenario, state, t, perturbed,
                                            config)
  return observation, normalized, mask, t, perturbed, jnp.bool_(False)


def _aggregated_sample(scenario: TrainingScenario, t, rng, policy: Policy,
                       config: SampleConfig):
  """`_one_sample`'s outputs for the state `policy` reaches at t after
  `aggregation.rollout_steps` steps from the log, or with
  `perturbed_starts` from a drifted pose (the log's state where the SDC's
  log has a gap in those frames)."""
  m = config.aggregation.rollout_steps
  keys = jax.random.split(rng, m)

  def act(state, i):
    observation = tokenize.tokenize(state, scenario.static, config.tokenizer)
    return policy(observation, keys[i])

  start = log_replay_state(scenario, t - m)
  ok = _log_valid_since(scenario, t, m)
  perturbed = jnp.bool_(False)
  if config.aggregation.perturbed_starts:
    # Keys folded off `rng`, so that the policy's keys are those of a
    # rollout from the log.
    k_on, k_drift = jax.random.split(jax.random.fold_in(rng, 1))
    p = config.perturbation
    perturbed = (jax.random.uniform(k_on) < p.probability) & (
        _log_valid_since(scenario, t, m + p.drift_steps))
    start = jax.tree.map(lambda a, b: jnp.where(perturbed, a, b),
                         _drifted_state(scenario, t - m, k_drift, config),
                         start)
  rolled = _drive(start, m, act)
  state = jax.tree.map(lambda a, b: jnp.where(ok, a, b), rolled,
                       log_replay_state(scenario, t))
  observation, normalized, mask = _labelled(scenario, state, t, ok, config)
  return observation, normalized, mask, t, perturbed & ok, ok


def make_samples(scenarios: TrainingScenario, rng: jax.Array,
                 config: SampleConfig, policy: Policy | None = None
                 ) -> Samples:
  """F samples from each of `scenarios [B]` (jittable; `config` static).

  `policy` drives the aggregated frames (needed when
  `config.aggregation.frames > 0`).
  """
  batch = scenarios.batch_shape
  chex.assert_rank(scenarios.object_metadata.is_sdc, 2)
  num_aggregated = config.aggregation.frames
  if num_aggregated and policy is None:
    raise ValueError('make_samples: data.aggregation.frames='
                     f'{num_aggregated} needs the policy that drives them')
  keys = jax.random.split(rng, batch[0])

  def per_scenario(scenario, key):
    k_frames, k_samples = jax.random.split(key)
    frames = _draw_frames(scenario, k_frames, config)
    sample_keys = jax.random.split(k_samples, config.frames_per_scenario)
    one = lambda t, key: _one_sample(scenario, t, key, config)
    if not num_aggregated:
      return jax.vmap(one)(frames, sample_keys)
    rolled = lambda t, key: _aggregated_sample(scenario, t, key, policy,
                                               config)
    first = jax.vmap(rolled)(frames[:num_aggregated],
                             sample_keys[:num_aggregated])
    if num_aggregated == config.frames_per_scenario:
      return first
    rest = jax.vmap(one)(frames[num_aggregated:],
                         sample_keys[num_aggregated:])
    return jax.tree.map(lambda a, b: jnp.concatenate([a, b], 0), first, rest)

  observation, targets, mask, frames, perturbed, aggregated = jax.vmap(
      per_scenario)(scenarios, keys)
  f, h = config.frames_per_scenario, config.action_space.horizon
  chex.assert_shape(targets, (*batch, f, h, actions_lib.ACTION_DIM))
  chex.assert_shape(mask, (*batch, f, h))
  weight = jnp.ones(frames.shape, jnp.float32)
  if config.at_rest_weight != 1.0:
    sdc = jnp.argmax(scenarios.object_metadata.is_sdc, axis=-1)
    logged, logged_valid = jax.vmap(
        lambda t: actions_lib.expert_action_targets(
            scenarios.log_trajectory, sdc, t, 1), in_axes=1, out_axes=1)(
                frames)  # [B, F, 1, 3], [B, F, 1]
    at_rest = logged_valid[..., 0] & (logged[..., 0, 0] < AT_REST_STEP)
    weight = jnp.where(at_rest, jnp.float32(config.at_rest_weight), weight)
  return Samples(observation=observation, targets=targets, mask=mask,
                 frames=frames, perturbed=perturbed, aggregated=aggregated,
                 weight=weight)
