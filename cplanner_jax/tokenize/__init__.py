"""Scene tokenizer (EasyChauffeur / PlanT style) and the route feature.

Entry points:
  build_static(scenario, config)        per scenario, NumPy, at load time;
  tokenize(state, static, config)       per step, jitted, batch-agnostic;
  make_observation_fn(static, config)   `observation_fn(state)` for
                                        `env.rollout`.
Layouts and their differences: `layouts.py`; numbers:
`cplanner_jax/configs/tokenizer.py`.
"""

from cplanner_jax.tokenize.config import TokenizerConfig
from cplanner_jax.tokenize.layouts import LatentDriverType
from cplanner_jax.tokenize.layouts import TokenType
from cplanner_jax.tokenize.layouts import slots
from cplanner_jax.tokenize.route import route_features
from cplanner_jax.tokenize.static import LogPath
from cplanner_jax.tokenize.static import Rectangles
from cplanner_jax.tokenize.static import TokenizerStatic
from cplanner_jax.tokenize.static import build_static
from cplanner_jax.tokenize.static import build_static_batch
from cplanner_jax.tokenize.tokens import Observation
from cplanner_jax.tokenize.tokens import ego_speed
from cplanner_jax.tokenize.tokens import make_observation_fn
from cplanner_jax.tokenize.tokens import raw_tokens
from cplanner_jax.tokenize.tokens import tokenize
