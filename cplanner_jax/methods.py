"""The methods: every ego policy the evaluator drives, by one name each.

A learned method's name is its planner kind (`config.planner.kind` of the
training config, `config.policy.name` of the evaluation config): the
evaluator checks that a checkpoint holds that kind. Every other list of
names (the planner kinds, the generative and regression kinds, the
evaluator's policies, the seed-independent ones) is derived from
`METHODS` here, the package's lowest layer, so that models, planning,
training and evaluation import it without importing one another.
"""

from __future__ import annotations

import dataclasses

# What a method is: 'reference' (a scripted policy, no checkpoint),
# 'regression' (a planner that regresses its plan: one answer per scene) or
# 'generative' (a planner that samples its plan from noise).
FAMILIES = ('reference', 'regression', 'generative')


@dataclasses.dataclass(frozen=True)
class Method:
  """One ego policy.

  Attributes:
    name: the policy name, and for a learned method its planner kind.
    family: one of `FAMILIES`.
    default_steps: the sampler steps when `config.policy.steps` is None
      (None for the policies without a sampler: the reference ones; the
      regression heads take 1 and ignore it).
    compand: the action dimensions its training config compands
      (`config.planner.action.compand`).
  """

  name: str
  family: str
  default_steps: int | None = None
  compand: tuple[str, ...] = ()

  def __post_init__(self):
    if self.family not in FAMILIES:
      raise ValueError(f'method {self.name!r}: family {self.family!r} is not '
                       f'one of {FAMILIES}')

  @property
  def learned(self) -> bool:
    """Whether it reads a checkpoint (its planner kind is its name)."""
    return self.family != 'reference'

  @property
  def deterministic(self) -> bool:
    """Whether its rows are the same at every evaluation seed."""
    return self.family != 'generative'


# In the order the planner kinds have always been listed (`KINDS`).
METHODS = {m.name: m for m in (
    Method('expert', 'reference'),
    Method('constant_velocity', 'reference'),
    # One step: the paper's sampler.
    Method('consistency', 'generative', default_steps=1),
    # DPM-Solver++(2M) in 10 denoiser calls: the paper's comparison. EDM's
    # L2 loss does not survive dy's off-log correction labels at 12-16
    # sigma_data unless dy is companded: OR 19.5 / 15.0 without, 1.5 / 1.5
    # / 2.0 with, training seeds 0-2 on the selection split
    # (docs/results/diffusion_diagnosis.md). The L1 losses are robust to
    # those tails, and their rows were trained without it.
    Method('diffusion', 'generative', default_steps=10, compand=('dy',)),
    Method('mlp', 'regression', default_steps=1),
    Method('plant', 'regression', default_steps=1),
)}
# Names a config may still give, and the method they mean: the MLP
# decoder's policy was called 'mlp_decoder' before policy names and planner
# kinds were made the same words.
ALIASES = {'mlp_decoder': 'mlp'}

POLICIES = tuple(METHODS)
KINDS = tuple(n for n, m in METHODS.items() if m.learned)
GENERATIVE_KINDS = tuple(n for n, m in METHODS.items()
                         if m.family == 'generative')
REGRESSION_KINDS = tuple(n for n, m in METHODS.items()
                         if m.family == 'regression')
REFERENCE_POLICIES = tuple(n for n, m in METHODS.items()
                           if m.family == 'reference')
DETERMINISTIC = tuple(n for n, m in METHODS.items() if m.deterministic)


def canonical_name(name: str, field: str = 'config.policy.name') -> str:
  """The registry's name of policy `name` (an alias mapped to its method).

  Raises:
    ValueError: `name` names no method; the message names `field`.
  """
  canonical = ALIASES.get(name, name)
  if canonical not in METHODS:
    raise ValueError(f'{field}={name!r}: expected one of {POLICIES} (or an '
                     f'alias: {ALIASES})')
  return canonical


def get(name: str, field: str = 'config.policy.name') -> Method:
  """The method of policy `name` (or of its alias)."""
  return METHODS[canonical_name(name, field)]
