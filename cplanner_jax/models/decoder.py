"""The DiT decoder network F shared by the consistency and diffusion decoders.

The generative core (`cplanner_jax.generative`) owns the parametrisation:
it calls `F(c_in(t) x, time_input(t))` and forms `c_skip(t) x + c_out(t) F`.
This module is F alone:

    cond  = TimestepEmbedding(t_input) + route_feature            [.., D]
    a     = Dense(unflatten(x_scaled)) + positional embedding     [.., H, D]
    3 x   DiTBlock(a, cond, scene)  (AdaLN-Zero: self-attention over the H
          action tokens, cross-attention to the scene tokens, MLP)
    F     = FinalLayer(a, cond)                                   [.., H * 3]

AdaLN-Zero (DiT): every sub-layer reads `LN(a) * (1 + scale) + shift` and
its output is multiplied by `gate`, with (shift, scale, gate) a linear map of
SiLU(cond) initialised to zero, so each block starts as the identity. The
final layer is the paper's `FFN(beta * LN(a) + gamma)` with
`beta, gamma = Linear(SiLU(cond))`, where beta is applied as `1 + beta` (a
zero-initialised beta used as a plain factor would cut every gradient to
the layers below at the start) and the FFN's output layer is zero: a fresh
decoder returns F = 0 exactly, so the consistency output is exactly
`c_skip(t) x` and the EDM denoiser exactly `c_skip(sigma) x`.

Candidates and solver steps: the encoder runs once per planning step. The
decoder takes the scene with leading dims `[*b]` and actions with leading
dims `[*b, *c]` (c: candidate axes, any number, possibly none). The scene's
keys and values are projected once per scene, not per candidate: the
cross-attention stacks the candidates' action tokens along its query axis
(queries attend independently, so this equals a per-candidate attention).
"""

from __future__ import annotations

import math

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp

from cplanner_jax.models import actions as actions_lib
from cplanner_jax.models.timestep import TimestepEmbedding

_ZERO = nn.initializers.zeros_init()
_EMBED_INIT = nn.initializers.normal(stddev=0.02)


def _gelu(x: jax.Array) -> jax.Array:
  return nn.gelu(x, approximate=False)


def _norm(name: str) -> nn.LayerNorm:
  """LayerNorm without its own affine map (AdaLN supplies it)."""
  return nn.LayerNorm(epsilon=1e-6, use_bias=False, use_scale=False,
                      name=name)


def modulate(x: jax.Array, shift: jax.Array, scale: jax.Array) -> jax.Array:
  """`x * (1 + scale) + shift`: identity while shift = scale = 0."""
  return x * (1.0 + scale) + shift


class DiTBlock(nn.Module):
  """Self-attention, cross-attention and MLP, each AdaLN-Zero modulated."""

  width: int
  num_heads: int
  mlp_width: int

  @nn.compact
  def __call__(self, x: jax.Array, cond: jax.Array, scene: jax.Array,
               scene_mask: jax.Array) -> jax.Array:
    """One block.

    Args:
      x: `[B, K, H, D]` action tokens of K candidates.
      cond: `[B, K, D]`.
      scene: `[B, N, E]` scene tokens.
      scene_mask: `[B, N]` bool.

    Returns:
      `[B, K, H, D]`.
    """
    batch, candidates, horizon, width = x.shape
    modulation = nn.Dense(9 * width, kernel_init=_ZERO, bias_init=_ZERO,
                          name='modulation')(nn.silu(cond))
    (shift_sa, scale_sa, gate_sa, shift_ca, scale_ca, gate_ca, shift_mlp,
     scale_mlp, gate_mlp) = jnp.split(modulation[:, :, None, :], 9, axis=-1)

    h = modulate(_norm('self_attention_norm')(x), shift_sa, scale_sa)
    h = nn.MultiHeadDotProductAttention(
        num_heads=self.num_heads, qkv_features=width, out_features=width,
        name='self_attention')(h, h, h)  # over the H tokens of a candidate
    x = x + gate_sa * h

    h = modulate(_norm('cross_attention_norm')(x), shift_ca, scale_ca)
    queries = h.reshape(batch, candidates * horizon, width)
    h = nn.MultiHeadDotProductAttention(
        num_heads=self.num_heads, qkv_features=width, out_features=width,
        name='cross_attention')(queries, scene, scene,
                                mask=scene_mask[:, None, None, :])
    x = x + gate_ca * h.reshape(x.shape)

    h = modulate(_norm('mlp_norm')(x), shift_mlp, scale_mlp)
    h = nn.Dense(self.mlp_width, name='mlp_in')(h)
    h = nn.Dense(width, name='mlp_out')(_gelu(h))
    return x + gate_mlp * h


class FinalLayer(nn.Module):
  """`FFN((1 + beta) * LN(a) + gamma)` -> 3 values per action token, zero at
  initialisation."""

  width: int

  @nn.compact
  def __call__(self, x: jax.Array, cond: jax.Array) -> jax.Array:
    """`x [B, K, H, D]`, `cond [B, K, D]` -> `[B, K, H, 3]`."""
    modulation = nn.Dense(2 * self.width, kernel_init=_ZERO, bias_init=_ZERO,
                          name='modulation')(nn.silu(cond))
    beta, gamma = jnp.split(modulation[:, :, None, :], 2, axis=-1)
    h = modulate(_norm('norm')(x), gamma, beta)
    h = _gelu(nn.Dense(self.width, name='ffn_in')(h))
    return nn.Dense(actions_lib.ACTION_DIM, kernel_init=_ZERO,
                    bias_init=_ZERO, name='ffn_out')(h)


class DiTDecoder(nn.Module):
  """The network F of the generative decoders.

  Attributes:
    horizon: H, action steps (A = 3 H values).
    num_blocks, width (D), num_heads, mlp_width: the DiT blocks.
    freq_dim, max_period: the sinusoidal time embedding.

  Every attribute is required: the sizes are `cplanner_jax/configs/
  planner.py`'s `decoder` section, the horizon its `action.horizon`
  (`make_planner` passes them).
  """

  horizon: int
  num_blocks: int
  width: int
  num_heads: int
  mlp_width: int
  freq_dim: int
  max_period: float

  @nn.compact
  def __call__(self, x_scaled: jax.Array, t_input: jax.Array,
               route_feature: jax.Array, scene_tokens: jax.Array,
               scene_mask: jax.Array) -> jax.Array:
    """F(x_scaled, t_input | scene).

    Args:
      x_scaled: `[*b, *c, A]`, A = 3 H: the preconditioned noisy actions
        (`c_in(t) x`) of one or more candidates per scene.
      t_input: `[*b, *c]` (or anything broadcastable to it, e.g. a scalar),
        the time feature.
      route_feature: `[*b, D]`.
      scene_tokens: `[*b, N, E]` encoder output.
      scene_mask: `[*b, N]` bool.

    Returns:
      `[*b, *c, A]` float32.
    """
    if self.width % self.num_heads:
      raise ValueError(f'decoder.width {self.width} is not divisible by '
                       f'num_heads {self.num_heads}')
    action_dim = actions_lib.ACTION_DIM * self.horizon
    batch = scene_mask.shape[:-1]
    num_tokens, scene_width = scene_tokens.shape[-2:]
    chex.assert_shape(scene_tokens, batch + (num_tokens, scene_width))
    chex.assert_shape(route_feature, batch + (self.width,))
    if (x_scaled.shape[:len(batch)] != batch or
        x_scaled.shape[-1] != action_dim):
      raise ValueError(
          f'x_scaled {x_scaled.shape}: expected [*b, *c, {action_dim}] with '
          f'the scene batch b = {batch} leading')
    sample_shape = x_scaled.shape[:-1]
    candidate_shape = sample_shape[len(batch):]
    flat, candidates = math.prod(batch), math.prod(candidate_shape)

    x = x_scaled.astype(jnp.float32).reshape(
        flat, candidates, self.horizon, actions_lib.ACTION_DIM)
    t_input = jnp.broadcast_to(jnp.asarray(t_input, jnp.float32),
                               sample_shape).reshape(flat, candidates)
    route_feature = route_feature.reshape(flat, 1, self.width)
    scene = scene_tokens.reshape(flat, num_tokens, scene_width)
    scene_mask = scene_mask.reshape(flat, num_tokens).astype(bool)

    cond = TimestepEmbedding(self.width, self.freq_dim, self.max_period,
                             name='time_embedding')(t_input) + route_feature
    position = self.param('position_embedding', _EMBED_INIT,
                          (self.horizon, self.width), jnp.float32)
    h = nn.Dense(self.width, name='action_embedding')(x) + position
    for i in range(self.num_blocks):
      h = DiTBlock(self.width, self.num_heads, self.mlp_width,
                   name=f'block_{i}')(h, cond, scene, scene_mask)
    out = FinalLayer(self.width, name='final_layer')(h, cond)
    return out.reshape(sample_shape + (action_dim,))
