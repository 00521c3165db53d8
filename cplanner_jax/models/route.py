"""Route encoder: MLP-Mixer layers over S_route, pooled to one feature.

S_route is `[..., P, 3]` (P = 20 points of (x, y, yaw), `tokenize/route.py`).
Each point is embedded to the channel width W, then every layer does
(MLP-Mixer, LayerNorm before each MLP)

    S = S + MLP_tok(LN(S)^T)^T    # mixes the P points, hidden token_hidden
    S = S + MLP_ch(LN(S))         # mixes the W channels, hidden channel_hidden

and the result is LayerNorm-ed, mean-pooled over the valid points and
projected to the decoder width D.

Masked points (`route_mask` False: past the end of the log) never move
information. Their rows are zero on entry, the token-mixing input is zeroed
there *after* the LayerNorm (LN of a zero row is its bias, not zero), and
the rows are zeroed again after every residual update: the token-mixing MLP
writes its biases and mixtures of valid points into every position, and
without the reset those would be mixed back into the valid points by the
next layer, so a masked point would act like a (learned) pseudo-point.
Pooling divides by the number of valid points (an all-masked route pools to
zeros).

Each point also gets a learned position embedding of unit scale. Without
it a point at the ego's own pose embeds to the embedding's bias alone, a
row that is constant across channels at initialisation (and close to it
after), and the LayerNorm after it divides by that row's near-zero
spread: under log replay route point 0 is always (0, 0, 0), and the
gradient of `point_embedding`'s bias was 1e10 at initialisation and still
the largest in the model after training, so clipping made every update
mostly that term (docs/training_recipe.md, "Route embedding"). Values at masked points therefore cannot change the output, and a
masked point is equivalent to an absent one.
"""

from __future__ import annotations

import math

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp


def _gelu(x: jax.Array) -> jax.Array:
  return nn.gelu(x, approximate=False)


class MixerLayer(nn.Module):
  """One masked MLP-Mixer layer over `[B, P, W]`."""

  token_hidden: int
  channel_hidden: int

  @nn.compact
  def __call__(self, s: jax.Array, mask: jax.Array) -> jax.Array:
    """`s [B, P, W]` (zero at masked rows), `mask [B, P, 1]` -> `[B, P, W]`."""
    num_points, width = s.shape[-2:]
    y = jnp.where(mask, nn.LayerNorm(name='token_norm')(s), 0.0)
    y = jnp.swapaxes(y, -1, -2)  # [B, W, P]: an MLP over the points
    y = nn.Dense(self.token_hidden, name='token_in')(y)
    y = nn.Dense(num_points, name='token_out')(_gelu(y))
    s = jnp.where(mask, s + jnp.swapaxes(y, -1, -2), 0.0)
    y = nn.Dense(self.channel_hidden, name='channel_in')(
        nn.LayerNorm(name='channel_norm')(s))
    y = nn.Dense(width, name='channel_out')(_gelu(y))
    return jnp.where(mask, s + y, 0.0)


class RouteEncoder(nn.Module):
  """S_route -> route feature.

  Attributes (the sizes are `cplanner_jax/configs/planner.py`'s `route`
  section; `out_width` is its `decoder.width`):
    num_layers: Mixer layers.
    width: channel width W of the points.
    token_hidden: hidden width of the token-mixing MLP.
    channel_hidden: hidden width of the channel-mixing MLP.
    out_width: D, the width of the returned feature.
  """

  num_layers: int
  width: int
  token_hidden: int
  channel_hidden: int
  out_width: int

  @nn.compact
  def __call__(self, route: jax.Array, route_mask: jax.Array) -> jax.Array:
    """`route [..., P, 3]`, `route_mask [..., P]` -> `[..., out_width]`."""
    chex.assert_rank(route, route_mask.ndim + 1)
    chex.assert_equal_shape_prefix([route, route_mask], route_mask.ndim)
    batch, (num_points, num_features) = route.shape[:-2], route.shape[-2:]
    flat = math.prod(batch)
    mask = route_mask.reshape(flat, num_points, 1).astype(bool)
    route = route.reshape(flat, num_points, num_features).astype(jnp.float32)

    s = nn.Dense(self.width, name='point_embedding')(
        jnp.where(mask, route, 0.0))
    s = s + self.param('position_embedding', nn.initializers.normal(1.0),
                       (num_points, self.width))
    s = jnp.where(mask, s, 0.0)  # the embedding's bias
    for i in range(self.num_layers):
      s = MixerLayer(self.token_hidden, self.channel_hidden,
                     name=f'layer_{i}')(s, mask)
    s = jnp.where(mask, nn.LayerNorm(name='final_norm')(s), 0.0)
    count = jnp.maximum(jnp.sum(mask, axis=1), 1).astype(jnp.float32)
    pooled = jnp.sum(s, axis=1) / count
    feature = nn.Dense(self.out_width, name='projection')(pooled)
    return feature.reshape(batch + (self.out_width,))
