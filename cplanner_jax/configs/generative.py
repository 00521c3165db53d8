"""Consistency, EDM and DPM-Solver settings (`docs/CONSISTENCY.md`).

    .venv/bin/python benchmarks/consistency_toy.py
    .venv/bin/python -m pytest tests/generative -q

The numbers and their sources are written once, as the field defaults of
the frozen dataclasses of `cplanner_jax.generative.config` (the jit-static
arguments of the losses and samplers); this config is built from them, and
`cplanner_jax.generative.from_config` converts an edited one back (unknown
fields raise, naming them). Sections map one to one onto those dataclasses:
`schedule` -> `KarrasSchedule`, `ict` -> `ICTConfig`, `distill` ->
`DistillConfig`, `recon` -> `ReconConfig`, `loss` + those four ->
`ConsistencyConfig`, `edm` -> `EDMConfig`, `dpm_solver` ->
`DPMSolverConfig`. The EDM and DPM-Solver sections follow the schedule's
sigma range and sigma_data, and distillation iCT's Huber scale (`LINKS`:
one-way FieldReferences: an override of `schedule.*` moves them too, an
override of `dpm_solver.*` or `edm.*` changes that section alone), so by
default both decoders see one noise range.
"""

import ml_collections

from cplanner_jax import config_files
from cplanner_jax.generative import config as generative_config

# (section, field) -> the (section, field) it follows. The dataclasses'
# defaults already agree on each pair; the reference keeps them together
# under a command-line override of the source.
LINKS = {
    ('distill', 'huber_c_scale'): ('ict', 'huber_c_scale'),
    ('edm', 'sigma_min'): ('schedule', 'eps'),
    ('edm', 'sigma_max'): ('schedule', 't_max'),
    ('edm', 'sigma_data'): ('schedule', 'sigma_data'),
    ('dpm_solver', 'sigma_min'): ('schedule', 'eps'),
    ('dpm_solver', 'sigma_max'): ('schedule', 't_max'),
    ('dpm_solver', 'rho'): ('schedule', 'rho'),
}


def get_config() -> ml_collections.ConfigDict:
  defaults = generative_config.GenerativeConfig()
  config = ml_collections.ConfigDict()
  # Which consistency loss trains the decoder: 'recon' (the paper's L1
  # x0-regression), 'ict' (improved consistency training) or 'distill'
  # (consistency distillation from an EDM teacher).
  config.loss = defaults.consistency.loss
  sections = generative_config.sections(defaults)
  for name, section in sections.items():
    built = config_files.config_dict_from(section)
    config[name] = ml_collections.ConfigDict()
    for field in built:
      # Sections are built in order, so a link's source is already there.
      source = LINKS.get((name, field))
      if source is None:
        # A None is a typed placeholder: its reference keeps the type.
        config[name][field] = (built.get_ref(field) if built[field] is None
                               else built[field])
        continue
      source_value = getattr(sections[source[0]], source[1])
      if built[field] != source_value:
        raise ValueError(
            f'cplanner_jax.generative.config: {name}.{field} default '
            f'{built[field]!r} is not {".".join(source)} {source_value!r}, '
            'which it follows (LINKS)')
      config[name][field] = config[source[0]].get_ref(source[1]).identity()
  return config
