"""The route encoder's gradient stays bounded on routes that start at the
ego's own pose (route point 0 is (0, 0, 0) under log replay)."""

import jax
import jax.numpy as jnp
import numpy as np
import optax
import pytest

from cplanner_jax.configs import planner as planner_config
from cplanner_jax.models import route as route_lib


def _gradient_norm(route, mask, seed):
  # The paper size's route encoder (the one trained), projected to 32.
  sizes = planner_config.get_config('paper').route
  encoder = route_lib.RouteEncoder(
      num_layers=sizes.num_layers, width=sizes.width,
      token_hidden=sizes.token_hidden, channel_hidden=sizes.channel_hidden,
      out_width=32)
  params = encoder.init(jax.random.PRNGKey(seed), route, mask)['params']
  target = jax.random.normal(jax.random.PRNGKey(seed + 1), (route.shape[0], 32))

  def loss(params):
    return jnp.mean(jnp.abs(encoder.apply({'params': params}, route, mask)
                            - target))

  return float(optax.tree.norm(jax.grad(loss)(params)))


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_gradient_is_bounded_when_the_route_starts_at_the_ego(seed):
  points = np.linspace(0.0, 0.5, 20, dtype=np.float32)
  driving = np.stack([points, 0.1 * points, 0 * points], axis=-1)
  stopped = np.zeros((20, 3), np.float32)  # an ego that never moves
  route = jnp.asarray(np.stack([driving, stopped]))
  mask = jnp.ones((2, 20), bool)
  # Without the position embedding a point at the origin embeds to the
  # bias alone (zero at initialisation) and the LayerNorm after it divides
  # by that row's zero spread: the norm here was about 1e5-1e10.
  assert _gradient_norm(route, mask, seed) < 10.0
