"""Regression heads of the baselines, on the same encoder and route feature.

Both return the normalised action chunk `[..., H * 3]` (the layout of
`actions.flatten`), trained by regression on the normalised expert targets.

* `MLPHead`, the paper's "MLP decoder" ablation: an MLP on
  `[CLS, route feature]`.
* `PlanTHead`, PlanT's waypoint head (Renz et al. 2022, after TransFuser):
  a GRU cell unrolled over the H steps. Its hidden state starts from
  `tanh(Dense([CLS, route feature]))`: PlanT starts from the CLS output
  alone and feeds a target point at every step; here the route feature
  (S_route, this project's navigation input) plays the target point's role
  once, in the initial state. The input of step k is the waypoint reached
  so far, (x, y, yaw) in the ego frame at step 0 (m, rad; zero at k = 0),
  and the output is step k's normalised DeltaLocal delta, which is
  denormalised (unclipped) and composed onto the waypoint for the next
  input. docs/LATENTDRIVER.md notes that the harness' PlanT head has 2 outputs
  where a waypoint needs 3; this one has 3.
"""

from __future__ import annotations

import flax.linen as nn
import jax
import jax.numpy as jnp

from cplanner_jax.models import actions as actions_lib


class MLPHead(nn.Module):
  """`[CLS, route feature]` -> normalised actions `[..., H * 3]`.

  Attributes:
    horizon: H.
    hidden_width, num_layers: the hidden Dense-GELU layers
      (`cplanner_jax/configs/planner.py`'s `mlp` section).
  """

  horizon: int
  hidden_width: int
  num_layers: int

  @nn.compact
  def __call__(self, cls: jax.Array, route_feature: jax.Array) -> jax.Array:
    """`cls [..., E]`, `route_feature [..., D]` -> `[..., H * 3]`."""
    h = jnp.concatenate([cls, route_feature], axis=-1)
    for i in range(self.num_layers):
      h = nn.gelu(nn.Dense(self.hidden_width, name=f'hidden_{i}')(h),
                  approximate=False)
    return nn.Dense(actions_lib.ACTION_DIM * self.horizon, name='output')(h)


def compose_step(waypoint: jax.Array, step: jax.Array) -> jax.Array:
  """Applies a DeltaLocal step `[..., 3]` (in the frame of `waypoint`) to
  the pose `waypoint [..., 3]` (x, y, yaw): `[..., 3]` (yaw not wrapped)."""
  cos, sin = jnp.cos(waypoint[..., 2]), jnp.sin(waypoint[..., 2])
  dx, dy = step[..., 0], step[..., 1]
  return jnp.stack([waypoint[..., 0] + cos * dx - sin * dy,
                    waypoint[..., 1] + sin * dx + cos * dy,
                    waypoint[..., 2] + step[..., 2]], axis=-1)


class _GRUStep(nn.Module):
  """One step of the waypoint GRU, scanned over the horizon."""

  gru_width: int
  action_space: actions_lib.ActionSpace

  @nn.compact
  def __call__(self, carry, _):
    hidden, waypoint = carry
    hidden, _ = nn.GRUCell(self.gru_width, name='gru')(hidden, waypoint)
    delta = nn.Dense(actions_lib.ACTION_DIM, name='output')(hidden)
    # Under `action.residual` the head does not see the ego's speed: its
    # waypoints are composed from the residual steps, i.e. relative to
    # driving on at constant speed.
    step = actions_lib.denormalize(
        delta, self.action_space, clip=False,
        ego_speed=0.0 if self.action_space.residual else None)
    return (hidden, compose_step(waypoint, step)), delta


class PlanTHead(nn.Module):
  """PlanT-style GRU waypoint head -> normalised actions `[..., H * 3]`.

  Attributes:
    action_space: horizon H and the normalisation ranges (the GRU's input
      is the raw waypoint, so it denormalises its own outputs).
    gru_width: the GRU's hidden size (`cplanner_jax/configs/planner.py`'s
      `plant.gru_width`).
  """

  action_space: actions_lib.ActionSpace
  gru_width: int

  @nn.compact
  def __call__(self, cls: jax.Array, route_feature: jax.Array) -> jax.Array:
    """`cls [..., E]`, `route_feature [..., D]` -> `[..., H * 3]`."""
    hidden = jnp.tanh(nn.Dense(self.gru_width, name='hidden_init')(
        jnp.concatenate([cls, route_feature], axis=-1)))
    waypoint = jnp.zeros(hidden.shape[:-1] + (actions_lib.ACTION_DIM,),
                         jnp.float32)
    unroll = nn.scan(_GRUStep, variable_broadcast='params',
                     split_rngs={'params': False},
                     length=self.action_space.horizon, out_axes=-2)
    _, deltas = unroll(self.gru_width, self.action_space, name='decoder')(
        (hidden, waypoint), None)  # [..., H, 3]
    return actions_lib.flatten(deltas)
