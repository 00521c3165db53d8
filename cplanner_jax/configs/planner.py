"""Planner model sizes: scene encoder, route encoder, decoder, action space.

    python -m cplanner_jax.model_summary --size paper

`get_config(size)` with size 'paper' (docs/PAPER.md: the bert-mini encoder of the
PlanT / EasyChauffeur baselines and the paper's DiT decoder), 'small' (a CPU
demo) or 'tiny' (unit tests). `cplanner_jax.models.make_planner(config)`
builds the `Planner` module from it; the repository's `configs/planner.py`
re-exports this function.

`kind` picks the decoder: 'consistency' and 'diffusion' share one DiT
network F (their parametrisations and training live in
`cplanner_jax.generative`), 'mlp' and 'plant' are the regression baselines.
"""

import ml_collections

from cplanner_jax import methods
from cplanner_jax.models import actions as actions_lib

SIZES = ('paper', 'small', 'tiny')
KINDS = methods.KINDS  # The learned methods of the registry.


def get_config(size: str = 'paper') -> ml_collections.ConfigDict:
  size = size or 'paper'
  if size not in SIZES:
    raise ValueError(f'cplanner_jax.configs.planner: unknown size {size!r} '
                     f'(expected one of {SIZES})')
  config = ml_collections.ConfigDict()
  config.size = size
  config.kind = 'consistency'  # One of KINDS.
  # The ego token's speed, projected and added to the route feature that
  # conditions every decoder. Off: the paper conditions on the timestep and
  # the route only; tried once for the at-rest failures of
  # docs/results/collisions.md (no better). A config.json without the
  # field: off.
  config.ego_speed_condition = False

  # BERT-style scene encoder (post-LN). Paper: the baselines' bert-mini,
  # 4 layers, width 256, 4 heads, FFN 1024, GELU, dropout 0.1.
  config.encoder = ml_collections.ConfigDict()
  config.encoder.num_layers = 4
  config.encoder.width = 256
  config.encoder.num_heads = 4
  config.encoder.ffn_width = 1024
  config.encoder.dropout = 0.1
  # Rows of the type embedding: TokenType.NUM_TYPES (8) covers the default
  # layout and LatentDriverType (5) the 'latentdriver' one.
  config.encoder.num_types = 8
  # Token budget (-1 = all 188 tokens). Reserved: only -1 is implemented.
  config.encoder.max_tokens = -1

  # MLP-Mixer route encoder over S_route (20 x (x, y, yaw)). docs/PAPER.md: token
  # (vector) mixing width 32, route-feature (channel) width 64. The number
  # of layers is open (the paper says "stacked"); 2 here.
  config.route = ml_collections.ConfigDict()
  config.route.num_layers = 2
  config.route.width = 64
  config.route.token_hidden = 32
  config.route.channel_hidden = 64

  # DiT decoder network F: 3 blocks, 4 heads, D = 256 (docs/PAPER.md); MLP ratio
  # 4 as in DiT; sinusoidal time embedding of 256 dims, max period 10000.
  # `width` is also the width of the route feature for every kind.
  config.decoder = ml_collections.ConfigDict()
  config.decoder.num_blocks = 3
  config.decoder.width = 256
  config.decoder.num_heads = 4
  config.decoder.mlp_width = 1024
  config.decoder.freq_dim = 256
  config.decoder.max_period = 10000.0

  # Regression baselines: 'mlp' (the paper's ablation) and 'plant' (PlanT's
  # GRU waypoint head; TransFuser's GRU width 64).
  config.mlp = ml_collections.ConfigDict()
  config.mlp.hidden_width = 256
  config.mlp.num_layers = 2
  config.plant = ml_collections.ConfigDict()
  config.plant.gru_width = 64

  config.action = action_config(actions_lib.ActionSpace())

  if size == 'small':
    config.encoder.update(num_layers=2, width=64, num_heads=4, ffn_width=128)
    config.decoder.update(num_blocks=2, width=64, num_heads=4, mlp_width=256)
    config.mlp.hidden_width = 64
  elif size == 'tiny':
    config.encoder.update(num_layers=1, width=32, num_heads=2, ffn_width=64)
    config.route.update(num_layers=1, width=16, token_hidden=8,
                        channel_hidden=16)
    config.decoder.update(num_blocks=1, width=32, num_heads=2, mlp_width=64,
                          freq_dim=32)
    config.mlp.update(hidden_width=32, num_layers=1)
    config.plant.gru_width = 16
  return config


def action_config(space: actions_lib.ActionSpace
                  ) -> ml_collections.ConfigDict:
  """The `action` block of `space` (`ActionSpace.from_config` reads it back).

  Actions: H steps of the ego-frame DeltaLocal (dx, dy, dyaw) per 0.1 s,
  normalised to [-1, 1] with LatentDriver's ranges (docs/LATENTDRIVER.md);
  the horizon is open in the paper, 1 = the executed step only. Horizon,
  ranges and statistics are `models/actions.py: ActionSpace`'s.
  """
  config = ml_collections.ConfigDict()
  config.horizon = space.horizon
  config.ranges = ml_collections.ConfigDict({
      name: (low, high)
      for name, low, high in zip(actions_lib.NAMES, space.low, space.high)})
  # Standardisation (models/actions.py): the trainer fits `mean` and `std`
  # of the range-normalised expert steps (dx, dy, dyaw) on the training
  # data before the run, when they are None, and writes them into the
  # workdir's config.json, so evaluation encodes as training did. The model
  # then sees each dimension at mean 0 and std generative sigma_data (0.5),
  # instead of dy and dyaw decisions of ~0.01 on the ranges. False, or a
  # config.json without these fields: the ranges alone (as before).
  config.standardize = True
  config.mean = space.mean  # (dx, dy, dyaw), fitted
  config.std = space.std  # (dx, dy, dyaw), fitted
  # Dimensions encoded through sigma_data asinh(. / sigma_data) after the
  # standardisation, e.g. ('dy',): the off-log correction labels put dy at
  # 12-16 sigma_data, which EDM's L2 loss does not survive
  # (docs/results/diffusion_diagnosis.md). None here; the training config
  # sets each method's own (`methods.Method.compand`: dy for diffusion). A
  # config.json without the field: none.
  config.compand = space.compand
  # dx as its residual from the ego's speed x dt (models/actions.py), on
  # `residual_range` (m per step) instead of dx's range. Off: its runs
  # drove as constant velocity does at this budget (docs/results/
  # collisions.md, "A fourth variant").
  config.residual = space.residual
  config.residual_range = space.residual_range
  return config
