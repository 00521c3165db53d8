"""The family registry: every scenario family, its modes, builder and weight.

Registering a family is one `Family` entry in `REGISTRY`. The generator's
schedule, the scenario ids' family codes, the suite config's default family
mix (`cplanner_jax/configs/suite.py`) and `build` all read it.
"""

from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from cplanner_jax.scenarios import maps
from cplanner_jax.scenarios.families import (corridor, crosswalk, junctions,
                                             merges, parked_street, u_turn)
from cplanner_jax.scenarios.families.common import Scene


@dataclasses.dataclass(frozen=True)
class Family:
  """One scenario family.

  Attributes:
    name: the family's name (config keys, manifests, renderings).
    code: two letters ending its scenario ids (`gen-va-0-17-ul`): fixed
      once registered, since ids are written into the data.
    modes: the expert's alternative decisions; the generator draws one.
    builder: `(rng, mode) -> Scene` in the canonical frame.
    weight: its default share of the suite's mix (relative).
  """

  name: str
  code: str
  modes: tuple[str, ...]
  builder: Callable[[np.random.Generator, str], Scene]
  weight: float


# The order is the generator's schedule order (`generate.family_schedule`):
# reordering changes which family each scenario index gets. Turns and
# interactions are weighted over real logs' share because they are the hard
# cases.
REGISTRY = (
    Family('unprotected_left', 'ul', ('go', 'yield'),
           junctions.unprotected_left, 2.0),
    Family('right_turn', 'rt', ('go', 'yield'), junctions.right_turn, 1.5),
    Family('u_turn', 'ut', ('go', 'yield'), u_turn.u_turn, 1.0),
    Family('lead_brake', 'lb', ('keep', 'change'), corridor.lead_brake, 1.5),
    Family('cut_in', 'ci', ('cut', 'keep'), corridor.cut_in, 1.5),
    Family('merge', 'mg', ('ahead', 'behind'), merges.merge, 1.0),
    Family('pass_stopped', 'ps', ('pass', 'wait'), corridor.pass_stopped,
           1.0),
    Family('cruise', 'cr', ('slow', 'fast'), corridor.cruise, 1.5),
    Family('stop_sign', 'ss', ('go', 'yield'), junctions.stop_sign, 1.5),
    Family('parked_street', 'pk', ('creep', 'wait'),
           parked_street.parked_street, 1.0),
    Family('crosswalk', 'cw', ('go', 'yield'), crosswalk.crosswalk, 1.0),
    Family('freeway_merge', 'fm', ('ahead', 'behind'), merges.freeway_merge,
           1.0),
)
BY_NAME = {f.name: f for f in REGISTRY}
FAMILIES = tuple(BY_NAME)
MODES = {f.name: f.modes for f in REGISTRY}


def _check_registry():
  codes = [f.code for f in REGISTRY]
  if len(BY_NAME) != len(REGISTRY) or len(set(codes)) != len(codes):
    raise ValueError(f'families.registry: family names and codes must be '
                     f'unique, got {[(f.name, f.code) for f in REGISTRY]}')


_check_registry()


def default_weights() -> dict:
  """name -> weight: the suite config's default `family_weights`."""
  return {f.name: f.weight for f in REGISTRY}


def check_weights(weights, source: str = 'the suite config') -> None:
  """Raises ValueError naming `source` and the field `family_weights` if
  `weights` names an unregistered family, has a weight that is not a
  number >= 0, or gives no family a positive weight."""
  unknown = sorted(set(weights) - set(BY_NAME))
  if unknown:
    raise ValueError(f'{source}: field family_weights: unknown families '
                     f'{unknown}; registered: {list(FAMILIES)} '
                     f'(cplanner_jax/scenarios/families/registry.py)')
  for name, weight in weights.items():
    if (isinstance(weight, bool) or not isinstance(weight, (int, float)) or
        not weight >= 0):
      raise ValueError(f'{source}: field family_weights.{name}: a weight '
                       f'must be a number >= 0, got {weight!r}')
  if not any(w > 0 for w in weights.values()):
    raise ValueError(f'{source}: field family_weights gives no family a '
                     f'positive weight')


def build(family: str, rng: np.random.Generator, mode: str) -> Scene:
  """Builds a canonical-frame scene (map + agents) of `family` in `mode`."""
  if family not in BY_NAME:
    raise ValueError(f'unknown scenario family {family!r}; expected one of '
                     f'{FAMILIES}')
  if mode not in MODES[family]:
    raise ValueError(f'unknown mode {mode!r} for family {family!r}; expected '
                     f'one of {MODES[family]}')
  scene = BY_NAME[family].builder(rng, mode)
  if not scene.road_map.conflicts:
    maps.finalize(scene.road_map)
  return dataclasses.replace(scene, family=family, mode=mode,
                             view_radius=float(rng.uniform(75.0, 110.0)))
