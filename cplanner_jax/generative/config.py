"""Frozen (hashable, jit-static) settings of the generative core.

The numbers live in one place, `cplanner_jax/configs/generative.py` (the
project's `ml_collections` config; the repository's `configs/generative.py`
re-exports it): every dataclass here takes its field defaults from that
module's `get_config()`, and `from_config` turns an edited ConfigDict of the
same sections into a `GenerativeConfig`. That config module is a leaf (it
imports only ml_collections), and `config_files` is the project's shared
section-to-dataclass conversion, so `generative/` imports no other layer.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from cplanner_jax import config_files
from cplanner_jax.configs import generative as generative_config

# Names accepted for `ConsistencyConfig.loss`.
LOSS_NAMES = ('recon', 'ict', 'distill')
# Names accepted for `DistillConfig.solver`.
SOLVER_NAMES = ('heun', 'euler')
# Names accepted for `DistillConfig.distance`.
DISTANCE_NAMES = ('l2', 'pseudo_huber')
# Names accepted for `DPMSolverConfig.grid`.
GRID_NAMES = ('logsnr', 'karras')

# The defaults of every field below (read once, at import).
_DEFAULTS = generative_config.get_config()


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

  eps: float = _DEFAULTS.schedule.eps
  t_max: float = _DEFAULTS.schedule.t_max
  num_steps: int = _DEFAULTS.schedule.num_steps
  rho: float = _DEFAULTS.schedule.rho
  sigma_data: float = _DEFAULTS.schedule.sigma_data
  time_scale: float = _DEFAULTS.schedule.time_scale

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

  p_mean: float = _DEFAULTS.ict.p_mean
  p_std: float = _DEFAULTS.ict.p_std
  s0: int = _DEFAULTS.ict.s0
  s1: int = _DEFAULTS.ict.s1
  huber_c_scale: float = _DEFAULTS.ict.huber_c_scale
  total_steps: int | None = _DEFAULTS.ict.total_steps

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

  solver: str = _DEFAULTS.distill.solver
  distance: str = _DEFAULTS.distill.distance
  huber_c_scale: float = _DEFAULTS.distill.huber_c_scale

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

  t_max_share: float = _DEFAULTS.recon.t_max_share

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

  loss: str = _DEFAULTS.loss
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

  p_mean: float = _DEFAULTS.edm.p_mean
  p_std: float = _DEFAULTS.edm.p_std
  log_uniform_share: float = _DEFAULTS.edm.log_uniform_share
  sigma_min: float = _DEFAULTS.edm.sigma_min
  sigma_max: float = _DEFAULTS.edm.sigma_max
  c_noise_scale: float = _DEFAULTS.edm.c_noise_scale
  sigma_data: float = _DEFAULTS.edm.sigma_data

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

  num_steps: int = _DEFAULTS.dpm_solver.num_steps
  grid: str = _DEFAULTS.dpm_solver.grid
  sigma_min: float = _DEFAULTS.dpm_solver.sigma_min
  sigma_max: float = _DEFAULTS.dpm_solver.sigma_max
  rho: float = _DEFAULTS.dpm_solver.rho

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
  """All of `cplanner_jax/configs/generative.py`, as dataclasses."""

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


def to_dict(config: GenerativeConfig) -> Mapping[str, Any]:
  """The inverse of `from_config`: the sections as plain dicts."""
  c = config.consistency
  return {'loss': c.loss,
          'schedule': dataclasses.asdict(c.schedule),
          'recon': dataclasses.asdict(c.recon),
          'ict': dataclasses.asdict(c.ict),
          'distill': dataclasses.asdict(c.distill),
          'edm': dataclasses.asdict(config.edm),
          'dpm_solver': dataclasses.asdict(config.dpm_solver)}
