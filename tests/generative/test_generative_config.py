"""The generative core's frozen dataclasses and `configs/generative.py`,
the ConfigDict built from them."""

import dataclasses
import pathlib

import jax
import pytest

from cplanner_jax import config_files
from cplanner_jax import generative
from cplanner_jax.configs import generative as generative_config

ROOT = pathlib.Path(__file__).resolve().parents[2]


def test_defaults_are_the_config_numbers():
  config = generative.from_config(generative_config.get_config())
  assert config == generative.GenerativeConfig()
  s = config.consistency.schedule
  assert (s.eps, s.t_max, s.num_steps, s.rho, s.sigma_data, s.time_scale) == (
      0.002, 80.0, 40, 7.0, 0.5, 250.0)
  assert config.consistency.loss == 'recon'
  ict = config.consistency.ict
  assert (ict.p_mean, ict.p_std, ict.s0, ict.s1, ict.huber_c_scale) == (
      -1.1, 2.0, 10, 1280, 0.00054)
  assert (config.edm.p_mean, config.edm.p_std, config.edm.c_noise_scale,
          config.edm.sigma_data) == (-1.2, 1.2, 0.25, 0.5)
  d = config.dpm_solver
  assert (d.num_steps, d.grid, d.sigma_min, d.sigma_max) == (10, 'logsnr',
                                                             0.002, 80.0)
  assert config.consistency.distill.solver == 'heun'
  assert generative.to_dict(config) == generative_config.get_config().to_dict()
  hash(config)  # a jit-static argument


def test_the_repository_file_re_exports_the_package_config():
  from_file = config_files.load(ROOT / 'configs' / 'generative.py')
  assert from_file.to_dict() == generative_config.get_config().to_dict()


def test_schedule_overrides_follow_into_edm_and_dpm_solver_one_way():
  config = generative_config.get_config()
  config.schedule.eps = 0.001
  config.schedule.sigma_data = 0.25
  assert config.dpm_solver.sigma_min == 0.001
  assert config.edm.sigma_data == 0.25
  config.dpm_solver.sigma_min = 0.01  # does not move the schedule back
  assert config.schedule.eps == 0.001
  built = generative.from_config(config)
  assert built.consistency.schedule.eps == 0.001
  assert built.dpm_solver.sigma_min == 0.01


def test_ict_needs_the_total_steps():
  config = generative_config.get_config()
  config.loss = 'ict'
  with pytest.raises(ValueError, match='ict.total_steps'):
    generative.from_config(config)
  config.ict.total_steps = 80_000
  built = generative.from_config(config).consistency
  assert built.ict.steps_per_stage == 10_000


@pytest.mark.parametrize('edit, message', [
    (lambda c: setattr(c, 'loss', 'l1'), r"ConsistencyConfig.loss='l1'"),
    (lambda c: setattr(c.schedule, 'eps', 0.0), r'KarrasSchedule.eps=0.0'),
    (lambda c: setattr(c.schedule, 't_max', 0.001),
     r'KarrasSchedule.t_max=0.001'),
    (lambda c: setattr(c.schedule, 'num_steps', 1),
     r'KarrasSchedule.num_steps=1'),
    (lambda c: setattr(c.ict, 's1', 5), r'ICTConfig.s1=5'),
    (lambda c: setattr(c.distill, 'solver', 'rk4'),
     r"DistillConfig.solver='rk4'"),
    (lambda c: setattr(c.distill, 'distance', 'lpips'),
     r"DistillConfig.distance='lpips'"),
    (lambda c: setattr(c.edm, 'p_std', -1.0), r'EDMConfig.p_std=-1.0'),
    (lambda c: setattr(c.dpm_solver, 'grid', 'linear'),
     r"DPMSolverConfig.grid='linear'"),
    (lambda c: setattr(c.dpm_solver, 'num_steps', 0),
     r'DPMSolverConfig.num_steps=0'),
])
def test_invalid_values_name_the_field(edit, message):
  config = generative_config.get_config()
  edit(config)
  with pytest.raises(ValueError, match=message):
    generative.from_config(config)


def test_unknown_fields_are_named():
  with pytest.raises(ValueError, match=r"unknown field\(s\) \['sampler'\]"):
    generative.from_config({'loss': 'recon', 'sampler': {}})
  with pytest.raises(ValueError,
                     match=r"config.ict: unknown field\(s\) \['p_meen'\]"):
    generative.from_config({'ict': {'p_meen': -1.1}})
  # Missing sections keep their defaults; dataclasses pass through.
  built = generative.from_config(
      {'dpm_solver': generative.DPMSolverConfig(grid='karras')})
  assert built.dpm_solver.grid == 'karras'
  assert built.consistency == generative.ConsistencyConfig()


def test_configs_are_static_jit_arguments():
  config = generative.ConsistencyConfig(
      loss='ict', ict=generative.ICTConfig(total_steps=100))
  f = jax.jit(lambda step, c: generative.ict_num_scales(step, c.ict),
              static_argnums=1)
  assert int(f(50, config)) == 161
  assert dataclasses.replace(config, loss='recon') != config
