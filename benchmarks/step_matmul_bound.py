"""How fast can the paper-size planning step be on this CPU? Its matmuls at
their own shapes, against the 1024^3 rate the latency floor assumes.

    .venv/bin/python benchmarks/step_matmul_bound.py [--runs 50] [--tokens 189]

Issue 8's floor for one planning step is its FLOPs over the float32 rate of
a 1024^3 matmul. The step's matmuls are far smaller: at batch 1 the encoder
multiplies 189 tokens x 256 by 256 x 256 (attention projections) and by
256 x 1024 (FFN), and each head 189 x 64 by 64 x 189. This measures each
shape's rate on a fused chain of 32 such matmuls in one jitted program (no
per-call dispatch), adds up the step's large matmuls at those rates (the
time its matmuls alone need at batch 1), and times the fused step itself
in the same run. Prints a table and writes
benchmarks/results/step_matmul_bound.json.

Counted (paper config, batch 1, H = 1): per encoder layer the Q, K, V and
output projections, the two attention products per head and the FFN; per
decoder block the cross-attention's K and V projections of the scene
tokens. Everything else (the tokenizer, the route encoder, the decoder's
one-token layers, the softmaxes, layer norms and GELUs) is left out, so the
bound is low.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import jax
import jax.numpy as jnp

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax import generative, tokenize  # noqa: E402
from cplanner_jax.configs import planner as planner_config  # noqa: E402
from cplanner_jax.models import example_observation, make_planner  # noqa: E402
from cplanner_jax.planning import PolicyConfig, latency  # noqa: E402
from cplanner_jax.sim import env  # noqa: E402
from cplanner_jax.sim.config import PROTOCOL  # noqa: E402

CHAIN = 32


def chain_rate(m: int, k: int, n: int, runs: int) -> float:
  """FLOP/s of `[m, k] x [k, n]` in a jitted chain of `CHAIN` matmuls (half
  of them `[m, n] x [n, k]` back, a tanh between, so that none folds)."""
  a = jnp.full((m, k), 0.01, jnp.float32)
  ws = [jnp.full((k, n), 1e-3, jnp.float32) for _ in range(CHAIN // 2)]
  back = [jnp.full((n, k), 1e-3, jnp.float32) for _ in range(CHAIN // 2)]

  def chain(a, ws, back):
    for w, b in zip(ws, back):
      a = jnp.tanh((a @ w) @ b)
    return a

  ms = latency.median_ms(jax.jit(chain), (a, ws, back), runs)
  return CHAIN * 2 * m * k * n / (ms / 1e3)


def step_matmuls(config, tokens: int) -> list[tuple[str, tuple, int]]:
  """(name, (m, k, n), count) of the step's large matmuls at batch 1."""
  enc, dec = config.encoder, config.decoder
  width, heads = enc.width, enc.num_heads
  head = width // heads
  layers = enc.num_layers
  return [
      ('encoder Q, K, V, out projections', (tokens, width, width),
       4 * layers),
      ('encoder attention (per head, QK^T and AV)', (tokens, head, tokens),
       2 * heads * layers),
      ('encoder FFN (in and out)', (tokens, width, enc.ffn_width),
       2 * layers),
      ('decoder cross-attention K, V of the scene', (tokens, dec.width,
                                                      dec.width),
       2 * dec.num_blocks),
  ]


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--runs', type=int, default=50)
  parser.add_argument('--tokens', type=int, default=189,
                      help='scene slots the encoder attends over (188 + CLS)')
  parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                           'step_matmul_bound.json'))
  args = parser.parse_args()
  from benchmarks.planner_latency import _scenario  # noqa: E402
  config = planner_config.get_config('paper')
  config.kind = 'consistency'
  big_rate = chain_rate(1024, 1024, 1024, 20)
  rows, bound_ms = [], 0.0
  for name, (m, k, n), count in step_matmuls(config, args.tokens):
    rate = chain_rate(m, k, n, args.runs)
    flops = count * 2 * m * k * n
    ms = 1e3 * flops / rate
    bound_ms += ms
    rows.append({'matmuls': name, 'shape': [m, k, n], 'count': count,
                 'gflop_per_s': rate / 1e9,
                 'share_of_1024_rate': rate / big_rate,
                 'mflop': flops / 1e6, 'ms_at_shape_rate': ms,
                 'ms_at_1024_rate': 1e3 * flops / big_rate})
  scenario, source = _scenario()
  tokenizer = tokenize.TokenizerConfig()
  static = tokenize.build_static(scenario, tokenizer)
  state = env.reset(scenario, PROTOCOL)
  states = jax.tree.map(lambda a: a[None], state)
  statics = jax.tree.map(lambda a: jnp.asarray(a)[None], static)
  planner = make_planner(config, tokenizer)
  params = jax.jit(planner.init)(jax.random.key(0),
                                 example_observation((1,)))['params']
  step_fn = latency.make_step_fn(planner, PolicyConfig(steps=1),
                                 generative.GenerativeConfig(), tokenizer)
  rng = jax.random.key(1)
  step_ms = latency.median_ms(step_fn, (params, states, statics, rng),
                              args.runs)
  cost = step_fn.lower(params, states, statics, rng).compile().cost_analysis()
  cost = cost[0] if isinstance(cost, list) else cost
  floor_ms = 1e3 * float(cost['flops']) / big_rate

  print(f'paper-size one-step planning step, batch 1, {args.tokens} slots; '
        f'{source} scenario; jax {jax.__version__}; median of {args.runs}')
  print('| matmuls | shape (m, k, n) | count | GFLOP/s | of the 1024^3 rate '
        '| ms at this rate | ms at the 1024^3 rate |')
  print('|---|---|---|---|---|---|---|')
  for r in rows:
    print(f"| {r['matmuls']} | {' x '.join(map(str, r['shape']))} | "
          f"{r['count']} | {r['gflop_per_s']:.1f} | "
          f"{r['share_of_1024_rate']:.2f} | {r['ms_at_shape_rate']:.2f} | "
          f"{r['ms_at_1024_rate']:.2f} |")
  print(f'\n1024^3 rate {big_rate / 1e9:.1f} GFLOP/s. Fused step '
        f'{step_ms:.2f} ms; floor (XLA FLOPs / 1024^3 rate) {floor_ms:.2f} '
        f'ms, step / floor {step_ms / floor_ms:.2f}; these matmuls alone at '
        f'their own rates {bound_ms:.2f} ms = {bound_ms / floor_ms:.2f} x the '
        f'floor; step / that {step_ms / bound_ms:.2f}')
  write_results(args.out, {
      'source': source, 'jax': jax.__version__, 'tokens': args.tokens,
      'runs': args.runs, 'matmul_flops_per_s_1024': big_rate, 'rows': rows,
      'step_ms': step_ms, 'step_flops': float(cost['flops']),
      'floor_ms': floor_ms, 'matmul_bound_ms': bound_ms,
      'step_over_floor': step_ms / floor_ms,
      'bound_over_floor': bound_ms / floor_ms,
      'step_over_bound': step_ms / bound_ms})


if __name__ == '__main__':
  main()
