"""The generative core: schedules, consistency and EDM losses, samplers.

Pure functions of networks passed in as callables, `net(x_scaled [..., D],
t_input [...]) -> [..., D]`; no module lives here, and nothing of the
project is imported: the defaults are the dataclasses of `config.py`
(`cplanner_jax/configs/generative.py` is built from them). Formulas:
`docs/CONSISTENCY.md`.

Entry points:
  consistency_function(net, x, t, schedule)   f(x, t), f(x, eps) = x;
  consistency_loss(student_fn, target_fn, a, rng, step=, config=, ...)
                                              'recon' | 'ict' | 'distill';
  sample_onestep / sample_multistep           consistency sampling;
  edm_denoiser(net, x, sigma, sigma_data), edm_loss(...)
                                              the diffusion baseline;
  sample_dpm_solver(denoiser, rng, shape, config)
                                              DPM-Solver++(2M), 10 steps;
  from_config(ConfigDict) -> GenerativeConfig the frozen settings.
"""

from cplanner_jax.generative.config import ConsistencyConfig
from cplanner_jax.generative.config import DistillConfig
from cplanner_jax.generative.config import DPMSolverConfig
from cplanner_jax.generative.config import EDMConfig
from cplanner_jax.generative.config import from_config
from cplanner_jax.generative.config import GenerativeConfig
from cplanner_jax.generative.config import ICTConfig
from cplanner_jax.generative.config import KarrasSchedule
from cplanner_jax.generative.config import ReconConfig
from cplanner_jax.generative.config import LOSS_NAMES
from cplanner_jax.generative.config import to_dict
from cplanner_jax.generative.consistency import consistency_function
from cplanner_jax.generative.consistency import consistency_loss
from cplanner_jax.generative.consistency import consistency_scalings
from cplanner_jax.generative.consistency import distill_loss
from cplanner_jax.generative.consistency import ict_loss
from cplanner_jax.generative.consistency import pseudo_huber
from cplanner_jax.generative.consistency import recon_loss
from cplanner_jax.generative.consistency import recon_times
from cplanner_jax.generative.consistency import sample_multistep
from cplanner_jax.generative.consistency import sample_onestep
from cplanner_jax.generative.consistency import time_input
from cplanner_jax.generative.dpm_solver import dpm_solver_2m
from cplanner_jax.generative.dpm_solver import sample_dpm_solver
from cplanner_jax.generative.edm import edm_denoiser
from cplanner_jax.generative.edm import edm_loss
from cplanner_jax.generative.edm import edm_scalings
from cplanner_jax.generative.edm import ode_step
from cplanner_jax.generative.edm import training_sigmas
from cplanner_jax.generative.schedules import dpm_sigmas
from cplanner_jax.generative.schedules import ict_num_scales
from cplanner_jax.generative.schedules import karras_boundaries
from cplanner_jax.generative.schedules import karras_boundaries_padded
from cplanner_jax.generative.schedules import karras_sigmas
from cplanner_jax.generative.schedules import lognormal_index_probs
from cplanner_jax.generative.schedules import logsnr_sigmas
from cplanner_jax.generative.schedules import sample_lognormal_index
