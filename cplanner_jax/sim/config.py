"""Frozen configuration of the simulator (`docs/WAYMAX.md`).

These dataclasses are hashable, so a `SimConfig` is a static argument of
every jitted env function, and they own the simulator's defaults: the
evaluator's ml_collections config (`cplanner_jax/configs/evaluate.py`,
section `sim`) is built from `PROTOCOL` and maps back onto them with
`sim_config_from`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Mapping

from cplanner_jax import config_files

# Names accepted for `SimConfig.dynamics`.
DYNAMICS_NAMES = ('delta_local', 'delta_global', 'bicycle', 'state')
# Names accepted for `SimConfig.agents` (the non-ego objects).
AGENT_NAMES = ('log', 'idm', 'constant_velocity')


@dataclasses.dataclass(frozen=True)
class IDMConfig:
  """IDM route policy parameters; defaults are Waymax's (`docs/WAYMAX.md`).

  Attributes:
    desired_vel: v0, m/s.
    min_spacing: s0, m.
    safe_time_headway: T, s.
    max_accel: a, m/s^2.
    max_decel: b (comfortable deceleration), m/s^2; not a clip on accel.
    exponent: delta.
    lookahead_num_points: boxes copied ahead of the current one (10).
    lookahead_distance: m covered by those copies (10 m, i.e. every 1 m).
    end_distance: reached the end when the waypoint nearest to the advanced
      point lies within this distance of the last valid waypoint, m.
    off_route_distance: reached the end when the advanced point lies beyond
      this distance from its nearest waypoint, m.
    end_removal_speed: with `invalidate_on_end`, an agent at the end is
      removed only if its IDM speed exceeds this, m/s; slower ones freeze.
    lead_min_distance: a lead at distance 0 is put at this distance, m.
  """

  desired_vel: float = 30.0
  min_spacing: float = 2.0
  safe_time_headway: float = 2.0
  max_accel: float = 2.0
  max_decel: float = 4.0
  exponent: float = 4.0
  lookahead_num_points: int = 10
  lookahead_distance: float = 10.0
  end_distance: float = 0.05
  off_route_distance: float = 5.0
  end_removal_speed: float = 1.0
  lead_min_distance: float = 0.1

  def __post_init__(self):
    # Each of these divides or is divided by: 0 would give inf / NaN states.
    for name in ('desired_vel', 'max_accel', 'max_decel',
                 'lookahead_distance', 'lead_min_distance'):
      if not getattr(self, name) > 0:
        raise ValueError(f'IDMConfig.{name}={getattr(self, name)!r}: '
                         'expected > 0 (config.sim.idm)')
    if self.lookahead_num_points < 1:
      raise ValueError(f'IDMConfig.lookahead_num_points='
                       f'{self.lookahead_num_points!r}: expected >= 1 '
                       '(config.sim.idm)')


# Names accepted for `SimConfig.environment`.
ENVIRONMENT_NAMES = ('harness', 'waymax')
# Which objects invalid at the current frame may appear when their log does
# (`SimConfig.new_objects_enter`): every object; only those that replay the
# log (neither the SDC nor a sim agent drives them); none.
NEW_OBJECT_RULES = ('all', 'log_replayed', 'none')


@dataclasses.dataclass(frozen=True)
class SimConfig:
  """Everything a rollout needs to know statically.

  The default is the planning protocol (`PROTOCOL`): the planning harness's
  environment, IDM agents, DeltaLocal, 80 steps from frame 10.

  Attributes:
    environment: which closed loop the agents live in (`docs/WAYMAX.md`):
      * 'harness': the planning harness's environment (LatentDriver's fork of
        Waymax, where the paper's numbers come from): every non-SDC object is
        driven by `agents` with no frame-0 exclusion, no object the agents
        drive enters after frame 10 (objects that replay the log appear as
        the log has them, as in the harness's non-reactive evaluation), and
        `invalidate_on_end` is on.
      * 'waymax': upstream Waymax's planning environment: IDM skips objects
        whose frame-0 boxes overlap (with the invalid-box quirk), objects
        enter from the log, and `invalidate_on_end` is off.
    dynamics: the ego's dynamics model, one of `DYNAMICS_NAMES`.
    agents: the non-ego objects' policy, one of `AGENT_NAMES`. `log` replays
      the log (non-reactive); `idm` is Waymax's IDM route policy.
    idm: IDM parameters.
    invalidate_on_end: override of the environment's setting (None: keep
      it). IDM agents that reach the end of their route above
      `idm.end_removal_speed` are removed; slower ones freeze there.
    fix_frame0_overlap_quirk: Waymax excludes from IDM control every object
      whose log box at frame 0 overlaps another, and an object invalid at
      frame 0 has the box (-1, -1, -1 x -1), so all of those "overlap" each
      other and replay the log. True masks the frame-0 test by validity.
      Only the 'waymax' environment has that exclusion.
    allow_new_objects: override of the environment's setting (None: keep
      it). True: every object invalid at the current frame may appear when
      its log becomes valid (Waymax's `allow_new_objects_after_warmup`);
      False: none may.
    num_steps: closed-loop steps of a rollout (80: frames 10 -> 90).
    backend: 'jax' (this package) or 'waymax' (the optional adapter).
  """

  environment: str = 'harness'
  dynamics: str = 'delta_local'
  agents: str = 'idm'
  idm: IDMConfig = IDMConfig()
  invalidate_on_end: bool | None = None
  fix_frame0_overlap_quirk: bool = False
  allow_new_objects: bool | None = None
  num_steps: int = 80
  backend: str = 'jax'

  def __post_init__(self):
    if self.environment not in ENVIRONMENT_NAMES:
      raise ValueError(f'SimConfig.environment={self.environment!r}: '
                       f'expected one of {ENVIRONMENT_NAMES} '
                       '(config.sim.environment)')
    if self.dynamics not in DYNAMICS_NAMES:
      raise ValueError(f'SimConfig.dynamics={self.dynamics!r}: expected one '
                       f'of {DYNAMICS_NAMES}')
    if self.agents not in AGENT_NAMES:
      raise ValueError(f'SimConfig.agents={self.agents!r}: expected one of '
                       f'{AGENT_NAMES}')
    if self.backend not in ('jax', 'waymax'):
      raise ValueError(f'SimConfig.backend={self.backend!r}: expected '
                       "'jax' or 'waymax'")
    if not 1 <= self.num_steps <= 80:
      raise ValueError(f'SimConfig.num_steps={self.num_steps}: expected '
                       '1..80 (frames 10 -> 90)')

  @property
  def removes_agents_at_route_end(self) -> bool:
    """`invalidate_on_end` in effect: the override, else the environment's."""
    if self.invalidate_on_end is not None:
      return self.invalidate_on_end
    return self.environment == 'harness'

  @property
  def new_objects_enter(self) -> str:
    """Which objects may enter after the current frame, one of
    `NEW_OBJECT_RULES`: the override, else the environment's ('all' in
    upstream's; 'log_replayed' in the harness, which keeps out the objects
    it simulates but replays the others' logs whole)."""
    if self.allow_new_objects is not None:
      return 'all' if self.allow_new_objects else 'none'
    return 'all' if self.environment == 'waymax' else 'log_replayed'

  @property
  def frame0_exclusion(self) -> bool:
    """Whether IDM skips objects that overlap at frame 0 (upstream only)."""
    return self.environment == 'waymax'

  def describe(self) -> str:
    """One line naming the setting, for tables and summaries."""
    return (f'{self.environment} env, {self.agents} agents, '
            f'invalidate_on_end={self.removes_agents_at_route_end}, '
            f'new objects: {self.new_objects_enter}, {self.dynamics}, '
            f'{self.num_steps} steps')


# The planning protocol: every number this project reports is measured in it
# unless a table names another setting. The harness's environment with IDM
# agents, DeltaLocal waypoints, 80 steps from frame 10; the evaluator scores
# the SDC alone with exact metrics (`configs/evaluate.py`).
PROTOCOL = SimConfig(environment='harness', agents='idm',
                     dynamics='delta_local', num_steps=80)


def sim_config_from(sim: Mapping[str, Any]) -> SimConfig:
  """Builds a `SimConfig` from a mapping such as the evaluator's `config.sim`.

  Unknown keys raise, naming the field, so a typo in a config file is not
  silently ignored. `sim.idm` may itself be a mapping of `IDMConfig` fields.
  """
  sim = dict(sim.to_dict() if hasattr(sim, 'to_dict') else sim)
  if 'idm' in sim:
    sim['idm'] = config_files.dataclass_from_mapping(IDMConfig, sim['idm'],
                                                     'config.sim.idm')
  return config_files.dataclass_from_mapping(SimConfig, sim, 'config.sim')
