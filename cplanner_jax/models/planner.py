"""The planner network: scene encoder + route encoder + decoder or head.

    planner = make_planner(config)             # configs/planner.py
    params = planner.init(rng, example_observation((B,)))['params']
    encoding = planner.apply({'params': params}, observation,
                             method=Planner.encode)
    f = planner.apply({'params': params}, encoding, x_scaled, t_input,
                      method=Planner.decode_network)   # 'consistency'
    a = planner.apply({'params': params}, encoding,
                      method=Planner.regress)          # 'mlp', 'plant'

`encode` runs once per planning step; `decode_network` (the network F of
`cplanner_jax.generative`) then runs once per solver step, for any number of
candidates: pass `x_scaled [*b, *c, A]` with candidate axes c after the
encoding's batch axes b, and the encoding is broadcast (never recomputed).
`SceneEncoding` is a pytree, so it passes through `jit`, `scan` and
`vmap`. With `deterministic=False`, `encode` needs a 'dropout' rng.
"""

from __future__ import annotations

import math
from typing import Any

import chex
import flax.linen as nn
import jax
import jax.numpy as jnp
from flax import struct

from cplanner_jax import methods
from cplanner_jax.models import actions as actions_lib
from cplanner_jax.models.baselines import MLPHead, PlanTHead
from cplanner_jax.models.decoder import DiTDecoder
from cplanner_jax.models.encoder import SceneEncoder
from cplanner_jax.models.route import RouteEncoder
from cplanner_jax.models import token_budget
from cplanner_jax.tokenize.config import TokenizerConfig
from cplanner_jax.tokenize import tokens as tokens_lib
from cplanner_jax.tokenize.tokens import Observation

KINDS = methods.KINDS
GENERATIVE_KINDS = methods.GENERATIVE_KINDS
REGRESSION_KINDS = methods.REGRESSION_KINDS


@struct.dataclass
class SceneEncoding:
  """What the decoder needs of one observation, computed once.

  Attributes:
    tokens: `[..., 1 + N, E]` scene embeddings (CLS first, zeros at masked
      tokens).
    mask: `[..., 1 + N]` bool (the CLS True).
    cls: `[..., E]`.
    route_feature: `[..., D]`.
  """

  tokens: Any
  mask: Any
  cls: Any
  route_feature: Any


class Planner(nn.Module):
  """Encoder, route encoder and one decoder, by `kind`.

  Attributes:
    kind: 'consistency' | 'diffusion' (`decoder` is a `DiTDecoder`, the
      network F) | 'mlp' | 'plant' (`decoder` is a regression head).
    encoder: `SceneEncoder`.
    route_encoder: `RouteEncoder`, projecting to the decoder width.
    decoder: `DiTDecoder`, `MLPHead` or `PlanTHead`.
    action_space: horizon and normalisation (`actions.ActionSpace`).
    tokenizer: the layout of the observations (the token budget reads
      token positions in metres).
    ego_speed_embed: None, or a `nn.Dense` to the decoder width whose
      projection of the ego token's speed feature is added to the route
      feature, the condition every decoder reads (`planner.
      ego_speed_condition`, off by default: the paper's condition is the
      timestep and the route; docs/results/collisions.md).

  `make_planner` builds it from a planner config: no attribute has a
  default, so no size or setting is written here a second time.
  """

  kind: str
  encoder: SceneEncoder
  route_encoder: RouteEncoder
  decoder: nn.Module
  action_space: actions_lib.ActionSpace
  tokenizer: TokenizerConfig
  ego_speed_embed: nn.Module | None

  def encode(self, observation: Observation,
             deterministic: bool = True) -> SceneEncoding:
    """`Observation [...]` -> `SceneEncoding [...]` (with
    `encoder.max_tokens`, over the nearest valid tokens only).

    Deterministic (inference) calls encode a large batch a few observations
    at a time (`encode_group_size`): the same values, computed in a loop
    whose working set stays in the CPU cache (`docs/performance.md`).
    Training calls (dropout) encode the whole batch at once, as before, and
    so do calls on an accelerator, where the cache argument does not hold
    and a loop would only serialise the batch.
    """
    batch_shape = observation.mask.shape[:-1]
    batch = math.prod(batch_shape)
    group = encode_group_size(self.encoder, self.tokenizer.num_tokens)
    if (not deterministic or batch <= group or
        jax.default_backend() != 'cpu'):
      return self.encode_at_once(observation, deterministic)
    flat = jax.tree.map(
        lambda a: a.reshape((batch,) + a.shape[len(batch_shape):]),
        observation)
    looped = batch - batch % group
    groups = jax.tree.map(
        lambda a: a[:looped].reshape((-1, group) + a.shape[1:]), flat)
    # Parameters are shared by every group (broadcast, not scanned over).
    scan = nn.scan(
        lambda module, carry, obs: (carry, module.encode_at_once(obs, True)),
        variable_broadcast='params', split_rngs={'params': False})
    _, encoding = scan(self, None, groups)
    encoding = jax.tree.map(lambda a: a.reshape((looped,) + a.shape[2:]),
                            encoding)
    if looped < batch:  # the remainder, fewer than `group`, in one call
      rest = self.encode_at_once(jax.tree.map(lambda a: a[looped:], flat), True)
      encoding = jax.tree.map(lambda a, b: jnp.concatenate([a, b]),
                              encoding, rest)
    return jax.tree.map(
        lambda a: a.reshape(batch_shape + a.shape[1:]), encoding)

  def encode_at_once(self, observation: Observation,
                  deterministic: bool) -> SceneEncoding:
    """`encode` over the whole batch in one program (what `encode` runs per
    group). FLOP counts read this one: XLA's cost analysis counts the body
    of `encode`'s loop once, not once per group."""
    observation = token_budget.apply_token_budget(
        observation, self.encoder.max_tokens, self.tokenizer)
    tokens, mask, cls = self.encoder(observation.tokens, observation.types,
                                     observation.mask, deterministic)
    route_feature = self.route_encoder(observation.route,
                                       observation.route_mask)
    if self.ego_speed_embed is not None:
      # On the default layout's scale (speed / speed_scale).
      speed = tokens_lib.ego_speed(observation, self.tokenizer) / (
          self.tokenizer.speed_scale)
      route_feature = route_feature + self.ego_speed_embed(speed[..., None])
    return SceneEncoding(tokens=tokens, mask=mask, cls=cls,
                         route_feature=route_feature)

  def decode_network(self, encoding: SceneEncoding, x_scaled: jax.Array,
                     t_input: jax.Array) -> jax.Array:
    """F: `x_scaled [*b, *c, A]`, `t_input [*b, *c]` -> `[*b, *c, A]`."""
    if self.kind not in GENERATIVE_KINDS:
      raise ValueError(f"decode_network is for kinds {GENERATIVE_KINDS}; "
                       f"kind {self.kind!r} uses regress")
    return self.decoder(x_scaled, t_input, encoding.route_feature,
                        encoding.tokens, encoding.mask)

  def regress(self, encoding: SceneEncoding) -> jax.Array:
    """The baselines' normalised actions `[..., A]`."""
    if self.kind not in REGRESSION_KINDS:
      raise ValueError(f'regress is for kinds {REGRESSION_KINDS}; kind '
                       f'{self.kind!r} uses decode_network')
    return self.decoder(encoding.cls, encoding.route_feature)

  def __call__(self, observation: Observation, x_scaled=None, t_input=None,
               deterministic: bool = True) -> jax.Array:
    """Encode and decode once (for `init`): F, or the regression.

    `x_scaled` (`[..., A]`) and `t_input` (`[...]`) default to zeros.
    """
    encoding = self.encode(observation, deterministic)
    if self.kind in REGRESSION_KINDS:
      return self.regress(encoding)
    batch = observation.mask.shape[:-1]
    if x_scaled is None:
      x_scaled = jnp.zeros(batch + (self.action_space.dim,), jnp.float32)
    if t_input is None:
      t_input = jnp.zeros(x_scaled.shape[:-1], jnp.float32)
    return self.decode_network(encoding, x_scaled, t_input)


# A deterministic `Planner.encode` works on groups of observations whose
# per-layer working set (the attention scores and the FFN activations) is
# at most this many bytes. Measured on the project's 2-core CPU machine
# (1 MiB L2 per core, a shared L3; `benchmarks/planner_latency.py
# --breakdown`, under a heavy shared load): the whole batch of 64 at once
# ran 1.5 (paper size) to 16 (small size) times slower than groups of 2 and
# 4, and groups of 16 ran 3.5 times slower than groups of 4 (small size).
ENCODE_GROUP_BYTES = 11 * 2 ** 18


def encode_group_size(encoder: SceneEncoder, num_slots: int) -> int:
  """Observations per group of a deterministic `Planner.encode`: as many as
  keep one layer's `[heads, T, T]` attention scores plus its `[T,
  ffn_width]` FFN activations (float32, T = 1 + the token slots left by the
  budget) within `ENCODE_GROUP_BYTES`, at least 1 (4 at the small size, 2
  at the paper size, 28 for the demo's budget of 64 tokens)."""
  slots = num_slots if encoder.max_tokens == -1 else min(
      num_slots, encoder.max_tokens)
  length = 1 + slots
  per_observation = 4 * length * (encoder.num_heads * length +
                                  encoder.ffn_width)
  return max(1, ENCODE_GROUP_BYTES // per_observation)


def make_planner(config: Any,
                 tokenizer: TokenizerConfig = TokenizerConfig()) -> Planner:
  """The `Planner` of a planner config (`cplanner_jax/configs/planner.py`'s
  `get_config(size)`, given by the entry point) for observations of
  `tokenizer`'s layout."""
  kind = config.kind
  if kind not in KINDS:
    raise ValueError(f'planner.kind must be one of {KINDS}, got {kind!r}')
  space = actions_lib.ActionSpace.from_config(config.action)
  e, r, d = config.encoder, config.route, config.decoder
  encoder = SceneEncoder(
      num_layers=e.num_layers, width=e.width, num_heads=e.num_heads,
      ffn_width=e.ffn_width, dropout=e.dropout, num_types=e.num_types,
      max_tokens=e.max_tokens)
  route_encoder = RouteEncoder(
      num_layers=r.num_layers, width=r.width, token_hidden=r.token_hidden,
      channel_hidden=r.channel_hidden, out_width=d.width)
  if kind in GENERATIVE_KINDS:
    decoder = DiTDecoder(
        horizon=space.horizon, num_blocks=d.num_blocks, width=d.width,
        num_heads=d.num_heads, mlp_width=d.mlp_width, freq_dim=d.freq_dim,
        max_period=float(d.max_period))
  elif kind == 'mlp':
    decoder = MLPHead(horizon=space.horizon,
                      hidden_width=config.mlp.hidden_width,
                      num_layers=config.mlp.num_layers)
  else:
    decoder = PlanTHead(action_space=space,
                        gru_width=config.plant.gru_width)
  ego_speed_embed = None
  if config.get('ego_speed_condition', False):
    if tokenizer.layout != 'default':
      raise ValueError('planner.ego_speed_condition reads the default '
                       f'layout\'s ego token; tokenizer.layout is '
                       f'{tokenizer.layout!r}')
    ego_speed_embed = nn.Dense(d.width, name='ego_speed_embed')
  return Planner(kind=kind, encoder=encoder, route_encoder=route_encoder,
                 decoder=decoder, action_space=space, tokenizer=tokenizer,
                 ego_speed_embed=ego_speed_embed)


def example_observation(batch_shape: tuple[int, ...] = (),
                        tokenizer: TokenizerConfig = TokenizerConfig()
                        ) -> Observation:
  """A zero observation (every token and route point valid, type 0) with the
  tokenizer's shapes, for `init` and `jax.eval_shape`."""
  batch_shape = tuple(batch_shape)
  num_tokens, num_points = tokenizer.num_tokens, tokenizer.num_route_points
  observation = Observation(
      tokens=jnp.zeros(batch_shape + (num_tokens, tokenizer.num_features),
                       jnp.float32),
      types=jnp.zeros(batch_shape + (num_tokens,), jnp.int32),
      mask=jnp.ones(batch_shape + (num_tokens,), bool),
      route=jnp.zeros(batch_shape + (num_points, 3), jnp.float32),
      route_mask=jnp.ones(batch_shape + (num_points,), bool))
  chex.assert_tree_shape_prefix(observation, batch_shape)
  return observation
