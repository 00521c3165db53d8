"""Tiny planners, jitted once per (kind, horizon), and random observations.

The tests compile many small programs: `JIT` turns XLA's backend
optimisations off (they cost more compile time than they save here), and
parameters are initialised once per (kind, horizon) and shared (they do not
depend on the batch shape). 'diffusion' shares the 'consistency' parameters:
the two kinds are the same network (`test_param_counts.py` checks that
their parameter trees agree).

Imported by name (`import models_helpers`): pytest puts this folder on
`sys.path` (the test folders have no `__init__.py`, see tests/tokenize).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from cplanner_jax.configs import planner as planner_config
from cplanner_jax.models import Planner
from cplanner_jax.models import example_observation
from cplanner_jax.models import make_planner
from cplanner_jax.tokenize.layouts import TokenType
from cplanner_jax.tokenize.tokens import Observation

NUM_TOKENS = 188
NUM_FEATURES = 6
NUM_ROUTE_POINTS = 20


def tiny_config(kind: str, horizon: int = 1):
  config = planner_config.get_config('tiny')
  config.kind = kind
  config.action.horizon = horizon
  return config


HORIZON = 2  # the tests' default: more than one action token
GENERATIVE = ('consistency', 'diffusion')
JIT = functools.partial(
    jax.jit, compiler_options={'xla_backend_optimization_level': 0})


@functools.lru_cache(maxsize=None)
def tiny(kind: str, horizon: int = HORIZON):
  """`(planner, encode, decode)` jitted for the tiny config; decode is
  `decode_network(params, encoding, x, t)` for the generative kinds and
  `regress(params, encoding)` otherwise."""
  planner = make_planner(tiny_config(kind, horizon))
  encode = JIT(lambda params, obs: planner.apply(
      {'params': params}, obs, method=Planner.encode))
  if kind in GENERATIVE:
    decode = JIT(lambda params, enc, x, t: planner.apply(
        {'params': params}, enc, x, t, method=Planner.decode_network))
  else:
    decode = JIT(lambda params, enc: planner.apply(
        {'params': params}, enc, method=Planner.regress))
  return planner, encode, decode


@functools.lru_cache(maxsize=None)
def params(kind: str, horizon: int = HORIZON, seed: int = 0):
  """Freshly initialised parameters of the tiny planner."""
  if kind == 'diffusion':
    kind = 'consistency'
  planner = tiny(kind, horizon)[0]
  init = JIT(lambda rng, obs: planner.init(rng, obs)['params'])
  return init(jax.random.key(seed), example_observation((1,)))


def random_observation(seed: int, batch_shape=(2,),
                       num_tokens: int = NUM_TOKENS) -> Observation:
  """Random features, types 1..7 at valid tokens and a mix of padding (type
  0) and non-zero types at masked ones; about 40 % of the tokens and the
  last 6 route points plus one inner point masked."""
  rng = np.random.default_rng(seed)
  shape = tuple(batch_shape)
  mask = rng.random(shape + (num_tokens,)) > 0.4
  mask[..., 0] = True
  types = rng.integers(1, TokenType.NUM_TYPES, shape + (num_tokens,))
  padded = ~mask & (rng.random(mask.shape) < 0.5)
  types = np.where(padded, TokenType.PADDING, types)
  route_mask = np.ones(shape + (NUM_ROUTE_POINTS,), bool)
  route_mask[..., -6:] = False
  route_mask[..., 7] = False
  return Observation(
      tokens=jnp.asarray(rng.normal(size=shape + (num_tokens, NUM_FEATURES)),
                         jnp.float32),
      types=jnp.asarray(types, jnp.int32), mask=jnp.asarray(mask),
      route=jnp.asarray(rng.normal(size=shape + (NUM_ROUTE_POINTS, 3)),
                        jnp.float32),
      route_mask=jnp.asarray(route_mask))


def perturb(params, seed: int, scale: float = 0.2):
  """`params` plus Gaussian noise on every leaf (zero-initialised layers
  become non-zero, so the decoder's output is not identically 0). NumPy:
  eager `jax.random` would compile one program per leaf shape."""
  rng = np.random.default_rng(seed)
  return jax.tree.map(
      lambda leaf: jnp.asarray(
          np.asarray(leaf) + scale * rng.normal(size=leaf.shape),
          leaf.dtype), params)
