"""The planner's action: H ego-frame DeltaLocal steps, normalised to [-1, 1].

One step is the "waypoint" action of the Waymax planning baselines
(`docs/LATENTDRIVER.md`): the displacement (dx, dy, dyaw) over the next 0.1 s in
the ego frame at that step, applied with `sim.dynamics.DeltaLocal`. A model
predicts H steps ([..., H, 3], flattened to [..., H * 3] for the generative
core); the planner executes the first and replans every step.

Encoding (`normalize`, and its inverse `denormalize`) is two affine maps
per dimension. First LatentDriver's ranges (dx [-0.14, 6] m, dy [-0.35,
0.35] m, dyaw [-0.15, 0.15] rad per step) onto [-1, 1]. Then, when the
action space carries training statistics (`mean`, `std` of those
range-normalised expert steps over the training data, fitted by the
trainer, `cplanner_jax.train.action_statistics`), a standardisation to mean
0 and std `SIGMA_DATA` = 0.5 per dimension: the data scale the consistency
and EDM preconditionings assume (c_skip, c_out and c_in of
`cplanner_jax.generative`; `generative.schedule.sigma_data`).

Why: on the ranges alone the generated suite's expert steps have std 0.19
(dx), 0.010 (dy) and 0.088 (dyaw), so a lateral correction or a steering
decision is a residual of ~0.01 that the noise and the loss barely see.
Standardised, each dimension is a unit-scale decision (dy x 48, dyaw x 5.7,
dx x 2.6). It is chosen over a residual from the constant-velocity step
because it needs nothing but the action itself at every call site (the
samples, the policy, PlanT's waypoint GRU) and treats every learned method
alike. An action space without statistics (a config.json written before
them, an untrained planner) is the range map alone, bit for bit as before.

Companding (`compand`, off by default): the statistics are those of the
logged steps, but the recipe's off-log samples are labelled with the
expert's correction, and a 1 m lateral offset corrected over 10 steps is a
dy of ~13 standardised units (logged dy: std 0.5). EDM's L2 loss is then
made of dy's tails (docs/results/diffusion_diagnosis.md). A companded
dimension is encoded as SIGMA_DATA asinh(s / SIGMA_DATA) of its
standardised value s: the identity to first order near 0 (the logged
steps keep their resolution), logarithmic beyond (a correction of 13 is
about 2). Decoding applies the inverse (sinh) before the standardisation's.

The speed residual (`residual`, off by default): dx is encoded as its
difference from the constant-velocity step, the ego's current speed x dt,
on its own range (`residual_range`); the encoders take that speed
(`ego_speed`, m/s, the observation's: `tokenize.ego_speed`). DeltaLocal has
no inertia, so on absolute dx a planner trained on the states it reaches
itself drops its own speed and regresses every dx toward the mean: it
creeps out of queues at rest and runs slow at speed (docs/results/
collisions.md). On the residual its speed is the prior and the network
predicts the change. The executed dx is clipped to `low`/`high` after the
speed is added back.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import chex
import jax
import jax.numpy as jnp
import numpy as np

from cplanner_jax.data import datatypes
from cplanner_jax.sim.dynamics import DeltaLocal
from cplanner_jax.sim.dynamics import base

# The data standard deviation the preconditioning assumes: standardised
# actions have exactly this std per dimension, range-normalised ones about
# it at most (docs/CONSISTENCY.md).
SIGMA_DATA = 0.5
# The smallest std a standardisation divides by (range-normalised units):
# a dimension that never varies in a (toy) training split would divide by 0.
MIN_STD = 1e-3
ACTION_DIM = 3  # (dx, dy, dyaw)
NAMES = ('dx', 'dy', 'dyaw')


@dataclasses.dataclass(frozen=True)
class ActionSpace:
  """Horizon, normalisation ranges and statistics (hashable: a static
  argument).

  Attributes:
    horizon: H, the steps a model predicts.
    low, high: per-dimension (dx m, dy m, dyaw rad) range of one step that
      maps onto [-1, 1].
    mean, std: per-dimension mean and std of the range-normalised expert
      steps over the training data (None: no standardisation). Every
      horizon step shares them.
    compand: names (of `NAMES`) of the dimensions encoded through
      SIGMA_DATA asinh(. / SIGMA_DATA) after the standardisation; () = none.
    residual: dx is encoded as dx - ego speed x dt (the module docstring).
    residual_range: (low, high) m per step of that residual, which maps
      onto [-1, 1] in place of dx's `low`/`high` when `residual` is on.
  """

  horizon: int = 1
  low: tuple[float, float, float] = (-0.14, -0.35, -0.15)
  high: tuple[float, float, float] = (6.0, 0.35, 0.15)
  mean: tuple[float, float, float] | None = None
  std: tuple[float, float, float] | None = None
  compand: tuple[str, ...] = ()
  residual: bool = False
  residual_range: tuple[float, float] = (-0.6, 0.6)

  def __post_init__(self):
    if (not all(name in NAMES for name in self.compand) or
        len(set(self.compand)) != len(self.compand)):
      raise ValueError(f'action.compand={self.compand}: expected distinct '
                       f'names among {NAMES}')
    if self.horizon < 1:
      raise ValueError(f'action.horizon must be >= 1, got {self.horizon}')
    if len(self.low) != ACTION_DIM or len(self.high) != ACTION_DIM:
      raise ValueError('action ranges need 3 entries (dx, dy, dyaw)')
    if not all(h > l for l, h in zip(self.low, self.high)):
      raise ValueError(f'action ranges must have high > low, got '
                       f'low={self.low}, high={self.high}')
    if len(self.residual_range) != 2 or not (
        self.residual_range[1] > self.residual_range[0]):
      raise ValueError(f'action.residual_range={self.residual_range}: '
                       'expected (low, high) with high > low')
    if (self.mean is None) != (self.std is None):
      raise ValueError('action.mean and action.std: give both or neither, '
                       f'got mean={self.mean}, std={self.std}')
    if self.mean is not None:
      if len(self.mean) != ACTION_DIM or len(self.std) != ACTION_DIM:
        raise ValueError('action.mean and action.std need 3 entries (dx, '
                         f'dy, dyaw), got {self.mean}, {self.std}')
      if not all(s >= MIN_STD for s in self.std):
        raise ValueError(f'action.std={self.std}: expected >= {MIN_STD} '
                         'per dimension')

  @property
  def standardized(self) -> bool:
    return self.mean is not None

  @property
  def dim(self) -> int:
    """A = H * 3, the flat action size the generative core sees."""
    return self.horizon * ACTION_DIM

  @classmethod
  def from_config(cls, config: Any) -> 'ActionSpace':
    """From the planner config's `action` block (or an `ActionSpace`).

    Standardised with `mean` and `std` when `standardize` is true and they
    are set; `standardize` absent (a config.json written before it), false,
    or statistics not fitted yet (None): the ranges alone.
    """
    if isinstance(config, cls):
      return config
    ranges = config['ranges']
    stats = {'mean': None, 'std': None}
    if config.get('standardize', False) and (
        config.get('mean') is not None or config.get('std') is not None):
      stats = {name: None if config.get(name) is None else
               tuple(float(v) for v in config[name]) for name in stats}
    residual = {}
    if config.get('residual') is not None:  # absent before the option
      residual = {'residual': bool(config['residual']),
                  'residual_range': tuple(
                      float(v) for v in config['residual_range'])}
    return cls(horizon=int(config['horizon']),
               low=tuple(float(ranges[n][0]) for n in NAMES),
               high=tuple(float(ranges[n][1]) for n in NAMES),
               compand=tuple(str(n) for n in (config.get('compand') or ())),
               **stats, **residual)


def _affine(space: ActionSpace):
  """(centre, half range) `[3]` of what is encoded (dx's residual range
  under `residual`)."""
  low = np.asarray(space.low, np.float32)
  high = np.asarray(space.high, np.float32)
  if space.residual:
    low[0], high[0] = space.residual_range
  return (high + low) / 2, (high - low) / 2


def _speed_step(space: ActionSpace, ego_speed) -> jax.Array:
  """The constant-velocity step `[..., 3]` (ego_speed x dt, 0, 0) that a
  `residual` space encodes dx relative to; `ego_speed` broadcasts against
  the actions' leading dims `[...]`."""
  if ego_speed is None:
    raise ValueError('action.residual: encoding an action needs the ego\'s '
                     'speed (ego_speed=, m/s; tokenize.ego_speed)')
  dx = jnp.asarray(ego_speed, jnp.float32) * np.float32(DeltaLocal().dt)
  zeros = jnp.zeros_like(dx)
  return jnp.stack([dx, zeros, zeros], axis=-1)


def _standardization(space: ActionSpace):
  """(mean, std / SIGMA_DATA) of the range-normalised steps, `[3]` each."""
  return (np.asarray(space.mean, np.float32),
          np.asarray(space.std, np.float32) / np.float32(SIGMA_DATA))


def _companded(space: ActionSpace) -> np.ndarray:
  """`[3]` bool: the dimensions `space.compand` names."""
  return np.array([name in space.compand for name in NAMES])


def standardize(normalized: jax.Array, space: ActionSpace) -> jax.Array:
  """Range-normalised `[..., 3]` -> the model's encoding `[..., 3]`: mean 0
  and std SIGMA_DATA per dimension over the training data (unchanged for a
  space without statistics), then the `compand`ed dimensions through
  SIGMA_DATA asinh(. / SIGMA_DATA)."""
  encoded = jnp.asarray(normalized, jnp.float32)
  if space.standardized:
    mean, scale = _standardization(space)
    encoded = (encoded - mean) / scale
  if space.compand:
    encoded = jnp.where(_companded(space),
                        SIGMA_DATA * jnp.arcsinh(encoded / SIGMA_DATA),
                        encoded)
  return encoded


def unstandardize(encoded: jax.Array, space: ActionSpace) -> jax.Array:
  """The inverse of `standardize` (up to float32 rounding; a companded
  value beyond ~44 decodes to +-inf, which `denormalize` clips)."""
  encoded = jnp.asarray(encoded, jnp.float32)
  if space.compand:
    encoded = jnp.where(_companded(space),
                        SIGMA_DATA * jnp.sinh(encoded / SIGMA_DATA), encoded)
  if not space.standardized:
    return encoded
  mean, scale = _standardization(space)
  return encoded * scale + mean


def normalize(actions: jax.Array, space: ActionSpace = ActionSpace(), *,
              clip: bool = False, ego_speed=None) -> jax.Array:
  """Raw steps `[..., 3]` (m, m, rad) -> the model's encoding `[..., 3]`:
  onto [-1, 1] on the ranges, then `standardize`d if `space` has
  statistics.

  Not clipped by default: a logged step outside the ranges (e.g. a yaw jump
  of a standing car) maps outside [-1, 1], and the training pipeline decides
  whether to clip or mask it. `clip=True` clips to [-1, 1] on the ranges
  (before the standardisation). A `residual` space needs `ego_speed` (m/s,
  broadcasting against `[...]`) and encodes dx - ego_speed x dt.
  """
  centre, half = _affine(space)
  actions = jnp.asarray(actions, jnp.float32)
  if space.residual:
    actions = actions - _speed_step(space, ego_speed)
  out = (actions - centre) / half
  return standardize(jnp.clip(out, -1.0, 1.0) if clip else out, space)


def denormalize(normalized: jax.Array, space: ActionSpace = ActionSpace(), *,
                clip: bool = True, ego_speed=None) -> jax.Array:
  """The model's encoding `[..., 3]` -> raw steps `[..., 3]` (m, m, rad).

  Clipped to [-1, 1] on the ranges first by default (after undoing the
  standardisation): a sample beyond the training range (a one-step
  consistency sample is not bounded) is executed at the range's edge, never
  beyond it. `clip=False` is the inverse of `normalize` (exact without
  statistics, to float32 rounding with them). A `residual` space adds
  `ego_speed` x dt back to dx and, with `clip`, clips the sum to dx's
  `low`/`high` as well.
  """
  centre, half = _affine(space)
  normalized = unstandardize(normalized, space)
  if clip:
    normalized = jnp.clip(normalized, -1.0, 1.0)
  actions = normalized * half + centre
  if not space.residual:
    return actions
  actions = actions + _speed_step(space, ego_speed)
  if clip:
    actions = jnp.clip(actions, np.asarray(space.low, np.float32),
                       np.asarray(space.high, np.float32))
  return actions


def flatten(actions: jax.Array) -> jax.Array:
  """`[..., H, 3] -> [..., H * 3]` (step-major)."""
  return actions.reshape(actions.shape[:-2] + (-1,))


def unflatten(flat: jax.Array) -> jax.Array:
  """`[..., H * 3] -> [..., H, 3]`."""
  if flat.shape[-1] % ACTION_DIM:
    raise ValueError(f'flat actions need a multiple of 3 values, got '
                     f'{flat.shape}')
  return flat.reshape(flat.shape[:-1] + (-1, ACTION_DIM))


def expert_action_targets(log_trajectory: datatypes.Trajectory, sdc_index,
                          timestep, horizon: int,
                          dynamics: DeltaLocal = DeltaLocal()
                          ) -> tuple[jax.Array, jax.Array]:
  """The logged SDC's next H DeltaLocal steps from frame `timestep`.

  Step k (k = 0 .. H-1) is `dynamics.inverse(log[t + k], log[t + k + 1])`:
  each step is relative to the *logged* pose at frame t + k (chained along
  the log, not relative to frame t), the same inverse the simulator's
  expert uses.

  Args:
    log_trajectory: `[..., N, T]` logged trajectories.
    sdc_index: `[...]` (or scalar) int, the SDC's object slot.
    timestep: scalar or `[...]` int, the current frame t (0 <= t < T).
    horizon: H.
    dynamics: the DeltaLocal model (its `max_delta` clip applies).

  Returns:
    `(targets [..., H, 3] float32 raw (dx m, dy m, dyaw rad), zero where
    masked; mask [..., H] bool, False where frame t + k + 1 is past the end
    of the log or either frame of the step is invalid)`.
  """
  log_trajectory = jax.tree.map(jnp.asarray, log_trajectory)
  batch = log_trajectory.x.shape[:-2]
  num_frames = log_trajectory.num_timesteps
  sdc = jnp.broadcast_to(jnp.asarray(sdc_index, jnp.int32), batch)
  slot = jnp.broadcast_to(sdc[..., None, None], batch + (1, num_frames))
  sdc_log = jax.tree.map(
      lambda a: jnp.take_along_axis(a, slot, axis=-2)[..., 0, :],
      log_trajectory)  # fields [..., T]
  start = jnp.broadcast_to(jnp.asarray(timestep, jnp.int32), batch)
  frames = start[..., None] + jnp.arange(horizon + 1, dtype=jnp.int32)
  in_log = frames < num_frames
  frames = jnp.minimum(frames, num_frames - 1)
  window = jax.tree.map(lambda a: jnp.take_along_axis(a, frames, axis=-1),
                        sdc_log)  # fields [..., H + 1]
  current = jax.tree.map(lambda a: a[..., :-1], window)
  following = jax.tree.map(lambda a: a[..., 1:], window)
  action: base.Action = dynamics.inverse(current, following)
  mask = action.valid[..., 0] & in_log[..., 1:]
  targets = jnp.where(mask[..., None], action.data, 0.0).astype(jnp.float32)
  chex.assert_shape(targets, batch + (horizon, ACTION_DIM))
  return targets, mask
