"""Dynamics models behind one forward / inverse interface (`docs/WAYMAX.md`)."""

from cplanner_jax.sim.dynamics.base import (Action, DynamicsModel,
                                            apply_update, get_frame,
                                            set_frame)
from cplanner_jax.sim.dynamics.bicycle import InvertibleBicycleModel
from cplanner_jax.sim.dynamics.delta_global import DeltaGlobal
from cplanner_jax.sim.dynamics.delta_local import DeltaLocal
from cplanner_jax.sim.dynamics.state_dynamics import StateDynamics

_BY_NAME = {
    'delta_local': DeltaLocal,
    'delta_global': DeltaGlobal,
    'bicycle': InvertibleBicycleModel,
    'state': StateDynamics,
}


def get_dynamics(name: str) -> DynamicsModel:
  """The model named by `SimConfig.dynamics`."""
  if name not in _BY_NAME:
    raise ValueError(f'unknown dynamics {name!r}; expected one of '
                     f'{sorted(_BY_NAME)}')
  return _BY_NAME[name]()


__all__ = ['Action', 'DynamicsModel', 'DeltaGlobal', 'DeltaLocal',
           'InvertibleBicycleModel', 'StateDynamics', 'apply_update',
           'get_dynamics', 'get_frame', 'set_frame']
