"""Latency of one planning step (tokenize, encode, sample, choose), jitted.

Used by `benchmarks/planner_latency.py` (the full table) and by the demo
(one-step consistency against DPM-Solver-10 on the demo planner).
"""

from __future__ import annotations

import time
from typing import Any, Callable

import jax
import numpy as np

from cplanner_jax import generative
from cplanner_jax import tokenize
from cplanner_jax.models import Planner
from cplanner_jax.planning.policy import PolicyConfig, make_policy
from cplanner_jax.tokenize.config import TokenizerConfig


def median_ms(fn: Callable, args: tuple, runs: int) -> float:
  """Median wall time of `fn(*args)` in ms over `runs` calls, after a
  compile-and-warm-up call and one more."""
  jax.block_until_ready(fn(*args))
  jax.block_until_ready(fn(*args))
  times = []
  for _ in range(runs):
    start = time.perf_counter()
    jax.block_until_ready(fn(*args))
    times.append(time.perf_counter() - start)
  return 1e3 * float(np.median(times))


def make_step_fn(planner: Planner, policy_config: PolicyConfig,
                 generative_config: generative.GenerativeConfig,
                 tokenizer: TokenizerConfig) -> Callable:
  """Jitted `fn(params, states [B], statics [B], rng) -> action data
  [B, 3]`: one whole planning step fused in one program."""
  policy = make_policy(planner, generative_config, policy_config)

  def step(params: Any, states, statics, rng):
    return policy(params, tokenize.tokenize(states, statics, tokenizer),
                  rng).data

  return jax.jit(step)
