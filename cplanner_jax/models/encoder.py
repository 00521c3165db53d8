"""BERT-style scene encoder over the tokenizer's `Observation` tokens.

Post-LN, as BERT (and the bert-mini encoder of PlanT / EasyChauffeur that
docs/PAPER.md names): each layer is `x = LN(x + Drop(Attn(x)))`,
`x = LN(x + Drop(FFN(x)))`, GELU (exact, erf) in the FFN, and the embedding
sum is normalised and dropped out before the first layer.

Embedding: per token `Dense(C -> D)(features) + Embed(types)`, plus a
learned CLS vector prepended at position 0. There is no position embedding:
the tokens are a set (in the default layout their order is a distance rank,
which the x, y features already carry), and the type embedding tells road,
route, neighbours and ego apart.

Masking: a token whose `mask` is False never influences another position.
Its features are replaced by zeros and its type by padding before the
embedding (so any values there, even NaN, are ignored), it is excluded as a
key from every attention (the CLS, always valid, keeps each softmax
defined), and its output row is zeroed. Outputs at valid positions and the
CLS feature are therefore exactly independent of masked tokens.
"""

from __future__ import annotations

import math

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp

_EMBED_INIT = nn.initializers.normal(stddev=0.02)  # BERT's initializer range


def _gelu(x: jax.Array) -> jax.Array:
  return nn.gelu(x, approximate=False)


class EncoderLayer(nn.Module):
  """One post-LN transformer layer over `[B, T, D]`.

  Parameters: attention 4 (D^2 + D), FFN 2 D F + F + D, two LayerNorms 4 D.
  """

  width: int
  num_heads: int
  ffn_width: int
  dropout: float

  @nn.compact
  def __call__(self, x: jax.Array, attention_mask: jax.Array,
               deterministic: bool) -> jax.Array:
    """`x [B, T, D]`, `attention_mask [B, 1, 1, T]` (keys) -> `[B, T, D]`."""
    attention = nn.MultiHeadDotProductAttention(
        num_heads=self.num_heads, qkv_features=self.width,
        out_features=self.width, dropout_rate=self.dropout,
        # Flax's default drops the same attention entries for every batch
        # element; independent masks are ordinary dropout.
        broadcast_dropout=False, name='attention')
    update = attention(x, x, x, mask=attention_mask,
                       deterministic=deterministic)
    update = nn.Dropout(self.dropout)(update, deterministic=deterministic)
    x = nn.LayerNorm(name='attention_norm')(x + update)
    update = nn.Dense(self.ffn_width, name='ffn_in')(x)
    update = nn.Dense(self.width, name='ffn_out')(_gelu(update))
    update = nn.Dropout(self.dropout)(update, deterministic=deterministic)
    return nn.LayerNorm(name='ffn_norm')(x + update)


class SceneEncoder(nn.Module):
  """Scene tokens -> per-token embeddings and a CLS feature.

  Attributes:
    num_layers, width (D), num_heads, ffn_width, dropout: the transformer.
    num_types: rows of the type embedding (types must lie in
      [0, num_types); masked tokens are read as type 0).
    max_tokens: the token budget (`token_budget.py`), applied by
      `Planner.encode` before this module runs; -1 keeps every slot.

  Every attribute is required: the values are `cplanner_jax/configs/
  planner.py`'s `encoder` section (`make_planner` passes them).
  """

  num_layers: int
  width: int
  num_heads: int
  ffn_width: int
  dropout: float
  num_types: int
  max_tokens: int

  @nn.compact
  def __call__(self, tokens: jax.Array, types: jax.Array, mask: jax.Array,
               deterministic: bool = True
               ) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Encodes a batch of observations.

    Args:
      tokens: `[..., N, C]` float features (`Observation.tokens`).
      types: `[..., N]` int token types.
      mask: `[..., N]` bool, True for real tokens.
      deterministic: False applies dropout (needs a 'dropout' rng).

    Returns:
      `(embeddings [..., 1 + N, D] with the CLS at index 0 and zeros at
      masked tokens, mask [..., 1 + N] with the CLS True, cls [..., D])`.
    """
    if self.width % self.num_heads:
      raise ValueError(f'encoder.width {self.width} is not divisible by '
                       f'num_heads {self.num_heads}')
    chex.assert_rank(tokens, types.ndim + 1)
    chex.assert_equal_shape([types, mask])
    chex.assert_equal_shape_prefix([tokens, types], types.ndim)
    batch, (num_tokens, num_features) = tokens.shape[:-2], tokens.shape[-2:]
    flat = math.prod(batch)
    tokens = tokens.reshape(flat, num_tokens, num_features)
    mask = mask.reshape(flat, num_tokens).astype(bool)
    types = types.reshape(flat, num_tokens)

    # Masked tokens are read as zero features of type 0: whatever they hold
    # (padding, stale values, NaN) cannot reach the embedding.
    features = jnp.where(mask[..., None], tokens.astype(jnp.float32), 0.0)
    types = jnp.where(mask, types, 0).astype(jnp.int32)
    x = nn.Dense(self.width, name='token_embedding')(features)
    x = x + nn.Embed(self.num_types, self.width, embedding_init=_EMBED_INIT,
                     name='type_embedding')(types)
    cls = self.param('cls', _EMBED_INIT, (self.width,), jnp.float32)
    x = jnp.concatenate(
        [jnp.broadcast_to(cls, (flat, 1, self.width)), x], axis=1)
    x = nn.LayerNorm(name='embedding_norm')(x)
    x = nn.Dropout(self.dropout)(x, deterministic=deterministic)

    full_mask = jnp.concatenate([jnp.ones((flat, 1), bool), mask], axis=1)
    attention_mask = full_mask[:, None, None, :]  # keys only
    for i in range(self.num_layers):
      x = EncoderLayer(self.width, self.num_heads, self.ffn_width,
                       self.dropout, name=f'layer_{i}')(
                           x, attention_mask, deterministic)
    x = jnp.where(full_mask[..., None], x, 0.0)

    embeddings = x.reshape(batch + (num_tokens + 1, self.width))
    full_mask = full_mask.reshape(batch + (num_tokens + 1,))
    return embeddings, full_mask, embeddings[..., 0, :]
