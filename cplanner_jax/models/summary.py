"""Parameter counts and FLOPs of the planner networks.

What `python -m cplanner_jax.model_summary` prints per kind (that command
line sits above `configs`, the owner of the planner sizes; this layer takes
a planner config and reads none): parameter counts per component, and the
FLOPs of one planning step from XLA's cost analysis, on shapes alone.
"""

from __future__ import annotations

import math
from typing import Any

import jax
import jax.numpy as jnp

from cplanner_jax.models.planner import GENERATIVE_KINDS
from cplanner_jax.models.planner import Planner
from cplanner_jax.models.planner import example_observation
from cplanner_jax.models.planner import make_planner

COMPONENTS = ('encoder', 'route_encoder', 'decoder')


def count(tree: Any) -> int:
  """Number of scalars in a pytree of arrays or shape structs."""
  return sum(math.prod(leaf.shape) for leaf in jax.tree.leaves(tree))


def param_shapes(planner: Planner, batch_shape=(1,)) -> Any:
  """The planner's `params` as `ShapeDtypeStruct`s (nothing computed)."""
  variables = jax.eval_shape(planner.init, jax.random.key(0),
                             example_observation(batch_shape))
  return variables['params']


def parameter_counts(config) -> dict[str, int]:
  """`{encoder, route_encoder, decoder, total}` parameter counts."""
  params = param_shapes(make_planner(config))
  counts = {name: count(params[name]) for name in COMPONENTS}
  counts['total'] = count(params)
  return counts


def compiled_flops(fn, *args) -> float:
  """FLOPs of `jax.jit(fn)(*args)` from XLA's cost analysis. A `lax.scan`
  or while loop's body is counted once, whatever its trip count: count a
  loop's calls separately."""
  analysis = jax.jit(fn).lower(*args).compile().cost_analysis()
  # A dict in recent jax; a list with one dict per program in older ones.
  if isinstance(analysis, (list, tuple)):
    analysis = analysis[0] if analysis else {}
  return float((analysis or {}).get('flops', float('nan')))


def planning_step_flops(config, batch: int = 1) -> dict[str, float]:
  """FLOPs of `encode`, one decoder call, and both in one function."""
  planner = make_planner(config)
  params = param_shapes(planner, (batch,))
  observation = jax.eval_shape(lambda: example_observation((batch,)))
  encoding = jax.eval_shape(
      lambda p, o: planner.apply({'params': p}, o, method=Planner.encode),
      params, observation)
  a = planner.action_space.dim
  x = jax.ShapeDtypeStruct((batch, a), jnp.float32)
  t = jax.ShapeDtypeStruct((batch,), jnp.float32)

  def encode(p, o):  # Planner.encode's loop body would be counted once
    return planner.apply({'params': p}, o, True,
                         method=Planner.encode_at_once)

  if planner.kind in GENERATIVE_KINDS:
    def decode(p, e, x, t):
      return planner.apply({'params': p}, e, x, t,
                           method=Planner.decode_network)

    def step(p, o, x, t):
      return decode(p, encode(p, o), x, t)

    decode_args, step_args = (params, encoding, x, t), (params, observation,
                                                         x, t)
  else:
    def decode(p, e):
      return planner.apply({'params': p}, e, method=Planner.regress)

    def step(p, o):
      return decode(p, encode(p, o))

    decode_args, step_args = (params, encoding), (params, observation)
  return {'encode': compiled_flops(encode, params, observation),
          'decode': compiled_flops(decode, *decode_args),
          'step': compiled_flops(step, *step_args)}
