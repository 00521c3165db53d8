"""Frozen (hashable, jit-static) settings of the generative core.

The numbers live in one place, the field defaults of the dataclasses here,
with their sources. The project's `ml_collections` config
(`cplanner_jax/configs/generative.py`, re-exported by the repository's
`configs/generative.py`) is built from them (`to_dict`), and `from_config`
turns an edited ConfigDict of the same sections back into a
`GenerativeConfig`. `config_files` is the project's shared
section-to-dataclass conversion, so `generative/` imports no other layer.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from cplanner_jax import config_files

# Names accepted for `ConsistencyConfig.loss`.
LOSS_NAMES = ('recon', 'ict', 'distill')
# Names accepted for `DistillConfig.solver`.
SOLVER_NAMES = ('heun', 'euler')
# Names accepted for `DistillConfig.distance`.
DISTANCE_NAMES = ('l2', 'pseudo_huber')
# Names accepted for `DPMSolverConfig.grid`.
GRID_NAMES = ('logsnr', 'karras')

def _where(section: str, name: str) -> str:
  """The field's path in the ml_collections config ('' = top level)."""
  return f'config.{section}.{name}' if section else f'config.{name}'


def _check_positive(owner: str, section: str, **values):
  for name, value in values.items():
    if not value > 0:
      raise ValueError(f'{owner}.{name}={value!r}: expected > 0 '
                       f'({_where(section, name)})')


def _check_choice(owner: str, section: str, name: str, value, choices):
  if value not in choices:
    raise ValueError(f'{owner}.{name}={value!r}: expected one of {choices} '
                     f'({_where(section, name)})')


@dataclasses.dataclass(frozen=True)
class KarrasSchedule:
  """The consistency model's time range, boundaries and preconditioning.

  Attributes:
    eps: the smallest time, where f(x, eps) = x.
    t_max: T, the largest time; one-step samples start from x_T = T z.
    num_steps: N, the number of Karras boundaries t_0 = eps .. t_{N-1} = T
      (the paper's T = 40).
    rho: Karras exponent.
    sigma_data: data standard deviation of the preconditioning (0.5 for
      actions scaled to [-1, 1]).
    time_scale: the network's time feature is `time_scale * ln t`
      (`consistency.time_input`).
  """

  # Karras boundaries and the consistency preconditioning (docs/PAPER.md:
  # eps 0.002, T 80, N 40, rho 7).
  eps: float = 0.002
  t_max: float = 80.0
  num_steps: int = 40
  rho: float = 7.0
  # The data scale of the planner's actions in both of their encodings
  # (models/actions.py): range-normalised to [-1, 1] (configs written
  # before standardisation), or standardised per dimension from the
  # training data to mean 0 and std sigma_data exactly
  # (`planner.action.standardize`, the default), so that braking (a
  # residual of ~0.01 on the [-1, 1] range) and small steering corrections
  # are decisions at the scale the preconditioning and the noise levels are
  # built for.
  sigma_data: float = 0.5
  # openai's consistency models: 1000 * 0.25 ln t.
  time_scale: float = 250.0

  def __post_init__(self):
    _check_positive('KarrasSchedule', 'schedule', eps=self.eps, rho=self.rho,
                    sigma_data=self.sigma_data, time_scale=self.time_scale)
    if not self.t_max > self.eps:
      raise ValueError(f'KarrasSchedule.t_max={self.t_max!r}: expected > '
                       f'eps={self.eps!r} (config.schedule.t_max)')
    if self.num_steps < 2:
      raise ValueError(f'KarrasSchedule.num_steps={self.num_steps!r}: '
                       'expected >= 2 (config.schedule.num_steps)')


@dataclasses.dataclass(frozen=True)
class ICTConfig:
  """Improved consistency training (Song & Dhariwal 2023).

  Attributes:
    p_mean, p_std: the lognormal that the discretised index distribution
      follows: P(n) is the mass of N(p_mean, p_std^2) on
      [ln t_n, ln t_{n+1}].
    s0, s1: curriculum N(k) = min(s0 2^floor(k / K'), s1) + 1 boundaries at
      step k, K' = floor(K / (log2(s1 / s0) + 1)).
    huber_c_scale: pseudo-Huber c = huber_c_scale * sqrt(dim).
    total_steps: K, the trainer's total number of optimiser steps (None:
      unset; `ConsistencyConfig(loss='ict')` requires it).
  """

  # Song & Dhariwal 2023's settings.
  p_mean: float = -1.1
  p_std: float = 2.0
  s0: int = 10
  s1: int = 1280
  huber_c_scale: float = 0.00054
  # Only the trainer knows K, so loss='ict' requires it set.
  total_steps: int | None = None

  def __post_init__(self):
    _check_positive('ICTConfig', 'ict', p_std=self.p_std, s0=self.s0,
                    huber_c_scale=self.huber_c_scale)
    if self.s1 < self.s0:
      raise ValueError(f'ICTConfig.s1={self.s1!r}: expected >= s0='
                       f'{self.s0!r} (config.ict.s1)')
    if self.total_steps is not None and self.total_steps < 1:
      raise ValueError(f'ICTConfig.total_steps={self.total_steps!r}: '
                       'expected >= 1 or None (config.ict.total_steps)')

  @property
  def max_num_scales(self) -> int:
    """N(k) never exceeds s1 + 1: the static size of the boundary array."""
    return self.s1 + 1

  @property
  def steps_per_stage(self) -> int:
    """K' = floor(K / (log2(s1 / s0) + 1)), at least 1."""
    if self.total_steps is None:
      raise ValueError('ICTConfig.total_steps is unset: the iCT curriculum '
                       'needs the total number of training steps '
                       '(config.ict.total_steps)')
    stages = math.log2(self.s1 / self.s0) + 1
    return max(1, math.floor(self.total_steps / stages))


@dataclasses.dataclass(frozen=True)
class DistillConfig:
  """Consistency distillation from an EDM teacher (Song et al. 2023).

  Attributes:
    solver: the teacher's ODE step from t_{n+1} to t_n: 'heun' (EDM's
      second-order step, 2 teacher calls; the consistency-models paper's
      choice) or 'euler' (1 call).
    distance: 'l2' (mean squared error over entries, the paper's choice for
      non-image data) or 'pseudo_huber' (as iCT, unweighted).
    huber_c_scale: c = huber_c_scale * sqrt(dim) for 'pseudo_huber'.
  """

  solver: str = 'heun'
  distance: str = 'l2'
  huber_c_scale: float = ICTConfig.huber_c_scale

  def __post_init__(self):
    _check_choice('DistillConfig', 'distill', 'solver', self.solver,
                  SOLVER_NAMES)
    _check_choice('DistillConfig', 'distill', 'distance', self.distance,
                  DISTANCE_NAMES)
    _check_positive('DistillConfig', 'distill',
                    huber_c_scale=self.huber_c_scale)


def _check_share(owner: str, section: str, name: str, value):
  if not 0.0 <= value <= 1.0:
    raise ValueError(f'{owner}.{name}={value!r}: expected in [0, 1] '
                     f'({_where(section, name)})')


@dataclasses.dataclass(frozen=True)
class ReconConfig:
  """The paper's 'recon' loss.

  Attributes:
    t_max_share: the share of samples at t = T (one-step sampling's only
      time); the others are uniform over t_1 .. t_{N-1} (T included).
  """

  # The paper puts 1 / (N - 1) = 2.6 % at T. Half: one-step planning is
  # the default policy, and the other half keeps the boundaries that
  # multistep sampling queries trained (1.3 % each). 0: the paper's loss.
  t_max_share: float = 0.5

  def __post_init__(self):
    _check_share('ReconConfig', 'recon', 't_max_share', self.t_max_share)


@dataclasses.dataclass(frozen=True)
class ConsistencyConfig:
  """Which loss trains the consistency decoder, and its settings.

  Attributes:
    loss: one of `LOSS_NAMES` ('recon': the paper's; 'ict'; 'distill').
    schedule: boundaries and preconditioning.
    recon: the 'recon' loss's times (loss='recon').
    ict: iCT settings (loss='ict').
    distill: distillation settings (loss='distill').
  """

  # 'recon': the paper's L1 x0-regression, the reproduction default.
  loss: str = 'recon'
  schedule: KarrasSchedule = KarrasSchedule()
  recon: ReconConfig = ReconConfig()
  ict: ICTConfig = ICTConfig()
  distill: DistillConfig = DistillConfig()

  def __post_init__(self):
    _check_choice('ConsistencyConfig', '', 'loss', self.loss, LOSS_NAMES)
    if self.loss == 'ict' and self.ict.total_steps is None:
      raise ValueError("ConsistencyConfig.loss='ict' needs "
                       'ict.total_steps (K of the curriculum) set '
                       '(config.ict.total_steps)')


@dataclasses.dataclass(frozen=True)
class EDMConfig:
  """The EDM diffusion decoder (Karras et al. 2022).

  Attributes:
    p_mean, p_std: EDM's training noise levels ln sigma ~ N(p_mean,
      p_std^2).
    log_uniform_share: the share of training noise levels drawn instead
      uniform in ln sigma over [sigma_min, sigma_max] (the sampler's
      range).
    sigma_min, sigma_max: that range.
    c_noise_scale: the network's noise feature c_noise = c_noise_scale *
      ln sigma (EDM: 0.25).
    sigma_data: preconditioning data standard deviation.
  """

  # EDM's lognormal puts 0.2 % of samples above sigma 10.
  p_mean: float = -1.2
  p_std: float = 1.2
  # DPM-Solver's first calls are at sigma 80, 28 and 9.6. 0.3 puts ~6 % of
  # samples above sigma 10 and about 3 % in each of the 10 log-spaced
  # solver intervals, while 70 % stay on the lognormal, where the loss is
  # hardest (sigma ~ sigma_data). 0: EDM's lognormal alone.
  log_uniform_share: float = 0.3
  # The consistency schedule's range and data scale, so that by default
  # both decoders see one noise range.
  sigma_min: float = KarrasSchedule.eps
  sigma_max: float = KarrasSchedule.t_max
  c_noise_scale: float = 0.25
  sigma_data: float = KarrasSchedule.sigma_data

  def __post_init__(self):
    _check_positive('EDMConfig', 'edm', p_std=self.p_std,
                    c_noise_scale=self.c_noise_scale,
                    sigma_data=self.sigma_data, sigma_min=self.sigma_min)
    _check_share('EDMConfig', 'edm', 'log_uniform_share',
                 self.log_uniform_share)
    if not self.sigma_max > self.sigma_min:
      raise ValueError(f'EDMConfig.sigma_max={self.sigma_max!r}: expected '
                       f'> sigma_min={self.sigma_min!r} '
                       '(config.edm.sigma_max)')


@dataclasses.dataclass(frozen=True)
class DPMSolverConfig:
  """DPM-Solver++(2M) sampling of the EDM decoder.

  Attributes:
    num_steps: denoiser calls; the grid has `num_steps` sigmas from
      sigma_max down to sigma_min, then 0.
    grid: 'logsnr' (uniform in ln sigma, Diffusion Planner's spacing) or
      'karras' (rho spacing).
    sigma_min, sigma_max: the grid's range; x_T = sigma_max z.
    rho: the 'karras' grid's exponent.
  """

  num_steps: int = 10
  grid: str = 'logsnr'
  # The consistency schedule's range (and its rho for the 'karras' grid).
  sigma_min: float = KarrasSchedule.eps
  sigma_max: float = KarrasSchedule.t_max
  rho: float = KarrasSchedule.rho

  def __post_init__(self):
    _check_choice('DPMSolverConfig', 'dpm_solver', 'grid', self.grid,
                  GRID_NAMES)
    if self.num_steps < 1:
      raise ValueError(f'DPMSolverConfig.num_steps={self.num_steps!r}: '
                       'expected >= 1 (config.dpm_solver.num_steps)')
    _check_positive('DPMSolverConfig', 'dpm_solver',
                    sigma_min=self.sigma_min, rho=self.rho)
    if not self.sigma_max > self.sigma_min:
      raise ValueError(f'DPMSolverConfig.sigma_max={self.sigma_max!r}: '
                       f'expected > sigma_min={self.sigma_min!r} '
                       '(config.dpm_solver.sigma_max)')


@dataclasses.dataclass(frozen=True)
class GenerativeConfig:
  """The whole generative core's settings (the sections of
  `cplanner_jax/configs/generative.py`)."""

  consistency: ConsistencyConfig = ConsistencyConfig()
  edm: EDMConfig = EDMConfig()
  dpm_solver: DPMSolverConfig = DPMSolverConfig()


# Section of the ml_collections config -> the dataclass it builds.
_SECTIONS = {'schedule': KarrasSchedule, 'recon': ReconConfig,
             'ict': ICTConfig,
             'distill': DistillConfig, 'edm': EDMConfig,
             'dpm_solver': DPMSolverConfig}


def from_config(config: Any) -> GenerativeConfig:
  """Builds a `GenerativeConfig` from a ConfigDict or mapping.

  Args:
    config: `cplanner_jax.configs.generative.get_config()` or any subset of
      its sections (`loss`, `schedule`, `recon`, `ict`, `distill`, `edm`,
      `dpm_solver`); missing sections and fields keep their defaults (the
      training-time sampling shares of `recon` and `edm` included: a
      config written before them trains with today's defaults, and
      samples exactly as before, since sampling never reads them).

  Raises:
    ValueError: an unknown section or field (named), or an invalid value.
  """
  values = dict(config.to_dict() if hasattr(config, 'to_dict') else config)
  known = {'loss', *_SECTIONS}
  unknown = sorted(set(values) - known)
  if unknown:
    raise ValueError(f'generative config: unknown field(s) {unknown}; '
                     f'expected a subset of {sorted(known)}')
  parts = {name: config_files.dataclass_from_mapping(cls, values[name],
                                                    f'config.{name}')
           for name, cls in _SECTIONS.items() if name in values}
  consistency = ConsistencyConfig(
      loss=values.get('loss', ConsistencyConfig.loss),
      **{k: parts[k] for k in ('schedule', 'recon', 'ict', 'distill')
         if k in parts})
  return GenerativeConfig(
      consistency=consistency,
      **{k: parts[k] for k in ('edm', 'dpm_solver') if k in parts})


def sections(config: GenerativeConfig) -> dict[str, Any]:
  """The dataclass of each section of the ml_collections config, by section
  name, in the config's order (`schedule`, `recon`, `ict`, `distill`, `edm`,
  `dpm_solver`; `loss` is the one top-level field)."""
  c = config.consistency
  return {'schedule': c.schedule, 'recon': c.recon, 'ict': c.ict,
          'distill': c.distill, 'edm': config.edm,
          'dpm_solver': config.dpm_solver}


def to_dict(config: GenerativeConfig) -> Mapping[str, Any]:
  """The inverse of `from_config`: the sections as plain dicts."""
  return {'loss': config.consistency.loss,
          **{name: dataclasses.asdict(section)
             for name, section in sections(config).items()}}
