"""Consistency, EDM and DPM-Solver settings (`docs/CONSISTENCY.md`).

    .venv/bin/python benchmarks/consistency_toy.py
    .venv/bin/python -m pytest tests/generative -q

This file is the only place these numbers are written: the frozen
dataclasses of `cplanner_jax.generative.config` (the jit-static arguments of
the losses and samplers) take their field defaults from `get_config()`, and
`cplanner_jax.generative.from_config` converts an edited ConfigDict (unknown
fields raise, naming them). Sections map one to one onto those dataclasses:
`schedule` -> `KarrasSchedule`, `ict` -> `ICTConfig`, `distill` ->
`DistillConfig`, `recon` -> `ReconConfig`, `loss` + those four ->
`ConsistencyConfig`, `edm` ->
`EDMConfig`, `dpm_solver` -> `DPMSolverConfig`. The EDM and DPM-Solver
sections follow the schedule's sigma range and sigma_data (one-way
FieldReferences: an override of `schedule.*` moves them too, an override of
`dpm_solver.*` or `edm.*` changes that section alone), so by default both
decoders see one noise range.
"""

import ml_collections


def get_config() -> ml_collections.ConfigDict:
  config = ml_collections.ConfigDict()

  # Which consistency loss trains the decoder: 'recon' (the paper's L1
  # x0-regression, the reproduction default), 'ict' (improved consistency
  # training) or 'distill' (consistency distillation from an EDM teacher).
  config.loss = 'recon'

  # Karras boundaries and the consistency preconditioning (docs/PAPER.md: eps
  # 0.002, T 80, N 40, rho 7). sigma_data 0.5 is the data scale of the
  # planner's actions in both of their encodings (models/actions.py):
  # range-normalised to [-1, 1] (configs written before standardisation),
  # or standardised per dimension from the training data to mean 0 and
  # std sigma_data exactly (`planner.action.standardize`, the default), so
  # that braking (a residual of ~0.01 on the [-1, 1] range) and small
  # steering corrections are decisions at the scale the preconditioning
  # and the noise levels are built for.
  config.schedule = ml_collections.ConfigDict()
  config.schedule.eps = 0.002
  config.schedule.t_max = 80.0
  config.schedule.num_steps = 40
  config.schedule.rho = 7.0
  config.schedule.sigma_data = 0.5
  # The network's time feature is time_scale * ln t (openai's consistency
  # models: 1000 * 0.25 ln t); see `generative.consistency.time_input`.
  config.schedule.time_scale = 250.0

  # 'recon': the share of samples put at t = T, the only time one-step
  # sampling queries; the rest is uniform over t_1 .. t_{N-1} as in the
  # paper (which puts 1 / (N - 1) = 2.6 % at T). Half: one-step planning
  # is the default policy, and the other half keeps the boundaries that
  # multistep sampling queries trained (1.3 % each). 0: the paper's loss.
  config.recon = ml_collections.ConfigDict()
  config.recon.t_max_share = 0.5

  # iCT (Song & Dhariwal 2023): discretised lognormal over the boundaries,
  # curriculum N(k) = min(s0 2^floor(k / K'), s1) + 1, pseudo-Huber
  # c = huber_c_scale * sqrt(dim).
  config.ict = ml_collections.ConfigDict()
  config.ict.p_mean = -1.1
  config.ict.p_std = 2.0
  config.ict.s0 = 10
  config.ict.s1 = 1280
  config.ict.huber_c_scale = 0.00054
  # K, the trainer's total number of optimiser steps: the curriculum needs
  # it, and only the trainer knows it, so loss='ict' requires it set.
  config.ict.total_steps = ml_collections.config_dict.placeholder(int)

  # Consistency distillation: one teacher ODE step t_{n+1} -> t_n.
  config.distill = ml_collections.ConfigDict()
  config.distill.solver = 'heun'  # 'heun' (2 teacher calls) | 'euler' (1)
  config.distill.distance = 'l2'  # 'l2' | 'pseudo_huber'
  config.distill.huber_c_scale = (
      config.ict.get_ref('huber_c_scale').identity())

  # EDM diffusion decoder (Karras et al. 2022), same sigma range. Training
  # noise levels: ln sigma ~ N(p_mean, p_std^2) (EDM's lognormal, which
  # puts 0.2 % of samples above sigma 10), mixed with a share
  # `log_uniform_share` drawn uniform in ln sigma over [sigma_min,
  # sigma_max], the range DPM-Solver's grid spans: its first calls are at
  # sigma 80, 28 and 9.6. 0.3 puts ~6 % of samples above sigma 10 and
  # about 3 % in each of the 10 log-spaced solver intervals, while 70 %
  # stay on the lognormal, where the loss is hardest (sigma ~ sigma_data).
  # 0: EDM's lognormal alone.
  config.edm = ml_collections.ConfigDict()
  config.edm.p_mean = -1.2
  config.edm.p_std = 1.2
  config.edm.log_uniform_share = 0.3
  config.edm.sigma_min = config.schedule.get_ref('eps').identity()
  config.edm.sigma_max = config.schedule.get_ref('t_max').identity()
  config.edm.c_noise_scale = 0.25  # c_noise = 0.25 ln sigma
  config.edm.sigma_data = config.schedule.get_ref('sigma_data').identity()

  # DPM-Solver++(2M) sampling of the EDM decoder from x_T = sigma_max z.
  config.dpm_solver = ml_collections.ConfigDict()
  config.dpm_solver.num_steps = 10  # denoiser calls
  config.dpm_solver.grid = 'logsnr'  # 'logsnr' (uniform ln sigma) | 'karras'
  config.dpm_solver.sigma_min = config.schedule.get_ref('eps').identity()
  config.dpm_solver.sigma_max = config.schedule.get_ref('t_max').identity()
  # The 'karras' grid's rho.
  config.dpm_solver.rho = config.schedule.get_ref('rho').identity()
  return config
