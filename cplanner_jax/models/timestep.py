"""Time embedding of the decoder: sinusoids, then Linear-SiLU-Linear.

The network sees the time feature the generative core chooses (e.g.
250 ln t for the consistency function, 0.25 ln sigma for EDM;
docs/CONSISTENCY.md), not t itself.
"""

from __future__ import annotations

import math

import flax.linen as nn
import jax
import jax.numpy as jnp


def sinusoidal_embedding(t_input: jax.Array, dim: int,
                         max_period: float) -> jax.Array:
  """`[...] -> [..., dim]`: `[cos(t w_k), sin(t w_k)]` for k < dim // 2.

  `w_k = max_period^(-k / (dim // 2))`, from 1 down to about 1/max_period,
  as in DiT (`dim` = d_freq counts the cos and sin halves together; an odd
  `dim` gets one zero column).
  """
  half = dim // 2
  frequencies = jnp.exp(-math.log(max_period) *
                        jnp.arange(half, dtype=jnp.float32) / half)
  angles = jnp.asarray(t_input, jnp.float32)[..., None] * frequencies
  embedding = jnp.concatenate([jnp.cos(angles), jnp.sin(angles)], axis=-1)
  if dim % 2:
    embedding = jnp.concatenate(
        [embedding, jnp.zeros_like(embedding[..., :1])], axis=-1)
  return embedding


class TimestepEmbedding(nn.Module):
  """`t_input [...] -> [..., width]`.

  Attributes:
    width: D.
    freq_dim: d_freq, the sinusoidal embedding's size.
    max_period: its longest period.

  The decoder passes its own (`cplanner_jax/configs/planner.py`'s
  `decoder` section).
  """

  width: int
  freq_dim: int
  max_period: float

  @nn.compact
  def __call__(self, t_input: jax.Array) -> jax.Array:
    x = sinusoidal_embedding(t_input, self.freq_dim, self.max_period)
    x = nn.silu(nn.Dense(self.width, name='dense_in')(x))
    return nn.Dense(self.width, name='dense_out')(x)
