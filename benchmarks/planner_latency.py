"""Latency of one planning step: one-step consistency against DPM-Solver.

    .venv/bin/python benchmarks/planner_latency.py [--runs 100]
        [--sizes paper,small] [--batches 1,64] [--samplers 0,3]
        [--breakdown]

Per (model size, sampler, batch) it times, jitted and after warm-up, the
median of `--runs` calls of: tokenize (the simulator state -> observation),
encode (once per planning step, for every sampler), sample (the decoder
calls of the sampler, plus candidate scoring), and the whole step fused in
one jitted function. Samplers: consistency with 1 and 2 steps, 8 candidates
of one-step consistency in one batch, and the EDM decoder with
DPM-Solver++(2M) in 10 steps.

FLOPs come from XLA's cost analysis of the compiled functions. A
`lax.scan` body is counted once by that analysis, so a sampler's FLOPs are
its number of decoder calls times one call's. The floor is the FLOPs
divided by a float32 matmul rate measured in the same run (1024^3); the JSON
also has the floor at the rate of a 189 x 256 x 1024 matmul, the largest
matmul of the paper encoder at batch 1. Prints a table
shaped like the paper's Table III and writes
benchmarks/results/planner_latency.json (one row per (model, sampler,
batch) with median_ms, flops and floor_ms). Untrained weights: the time of
a step does not depend on their values.

`--breakdown` also times the step's own parts per (size, batch), round
robin so that the machine's load hits them alike: encode as the planner
runs it (in groups of `encode_group_size` observations) and the whole batch
at once (as before the groups), the token budget, the embedding, one
encoder layer and its attention (at once and in groups), the route encoder
and one decoder call; the table gives each part's growth from the first
batch (64x the work: 64 is linear). The machine's load average is written
next to every row.
"""

from __future__ import annotations

import argparse
import os
import pathlib
import sys
import time

import flax.linen

import jax
import jax.numpy as jnp
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax import generative, tokenize  # noqa: E402
from cplanner_jax.configs import planner as planner_config  # noqa: E402
from cplanner_jax.data import reader  # noqa: E402
from cplanner_jax.models import Planner, example_observation, make_planner  # noqa: E402
from cplanner_jax.models import planner as planner_lib  # noqa: E402
from cplanner_jax.models import token_budget  # noqa: E402
from cplanner_jax.models.encoder import EncoderLayer, SceneEncoder  # noqa: E402
from cplanner_jax.models.summary import compiled_flops  # noqa: E402
from cplanner_jax.planning import (PolicyConfig, choose_action,  # noqa: E402
                                   sample_from_encoding)
from cplanner_jax.planning import latency  # noqa: E402
from cplanner_jax.sim import env  # noqa: E402
from cplanner_jax.sim.config import PROTOCOL  # noqa: E402

REAL = ROOT.parent / 'shared' / 'data' / 'womd' / 'motion_data_one_example.tfrecord'
# (label, planner kind, policy config, decoder calls per step)
SAMPLERS = (
    ('consistency, 1 step', 'consistency', PolicyConfig(steps=1), 1),
    ('consistency, 2 steps', 'consistency', PolicyConfig(steps=2), 2),
    ('consistency, 1 step, 8 candidates', 'consistency',
     PolicyConfig(steps=1, num_candidates=8), 1),
    ('diffusion, DPM-Solver++ 10 steps', 'diffusion', PolicyConfig(steps=10),
     10),
)


def _scenario():
  if REAL.exists():
    return next(iter(reader.read_scenarios(str(REAL)))), 'real tf.Example'
  from cplanner_jax.scenarios import generate  # pylint: disable=g-import-not-at-top
  scenario, _ = generate.generate_one('cruise', 'validation', 0, 0,
                                      generate.load_config())
  return scenario, 'generated'


def matmul_rate(m: int = 1024, k: int = 1024, n: int = 1024,
                runs: int = 20) -> float:
  """float32 FLOP/s of one jitted `[m, k] x [k, n]` matmul here, now."""
  a = jnp.ones((m, k), jnp.float32)
  b = jnp.ones((k, n), jnp.float32)
  fn = jax.jit(lambda x, y: x @ y)
  return 2 * m * k * n / (latency.median_ms(fn, (a, b), max(runs, 100)) / 1e3)


def interleaved_ms(fns: dict, runs: int) -> dict:
  """`{name: (fn, args)}` -> `{name: (min ms, median ms)}`, timed round
  robin (one call of each per round, after two warm-up calls) so that a
  change of the machine's load hits every part alike."""
  for fn, fn_args in fns.values():
    jax.block_until_ready(fn(*fn_args))
    jax.block_until_ready(fn(*fn_args))
  times = {name: [] for name in fns}
  for _ in range(runs):
    for name, (fn, fn_args) in fns.items():
      start = time.perf_counter()
      jax.block_until_ready(fn(*fn_args))
      times[name].append(time.perf_counter() - start)
  return {name: (1e3 * min(t), 1e3 * float(np.median(t)))
          for name, t in times.items()}


def breakdown(size: str, batch: int, observation, tokenizer, runs: int,
              max_tokens: int = -1) -> dict:
  """The step's own parts at one (size, batch), timed interleaved: encode
  (in groups, as the planner runs it, and the whole batch at once), the
  token budget, the embedding, one encoder layer and its attention (at once
  and in groups), the route encoder, one decoder call (one-step
  consistency, one candidate), with the token budget `max_tokens` (as the
  table's rows). Untrained weights."""
  config = planner_config.get_config(size)
  config.encoder.max_tokens = max_tokens
  planner = make_planner(config, tokenizer)
  params = jax.jit(planner.init)(jax.random.key(0),
                                 example_observation((1,)))['params']
  enc, e = planner.encoder, config.encoder
  group = planner_lib.encode_group_size(enc, tokenizer.num_tokens)
  budgeted = token_budget.apply_token_budget(observation, e.max_tokens,
                                             tokenizer)
  embed = SceneEncoder(num_layers=0, width=e.width, num_heads=e.num_heads,
                       ffn_width=e.ffn_width, dropout=e.dropout,
                       num_types=e.num_types, max_tokens=e.max_tokens)
  layer = EncoderLayer(e.width, e.num_heads, e.ffn_width, e.dropout)
  attention = flax.linen.MultiHeadDotProductAttention(
      num_heads=e.num_heads, qkv_features=e.width, out_features=e.width)
  x, full_mask, _ = embed.apply({'params': params['encoder']},
                                budgeted.tokens, budgeted.types,
                                budgeted.mask)
  key_mask = full_mask[:, None, None, :]
  layer_params = {'params': params['encoder']['layer_0']}
  attention_params = {'params': params['encoder']['layer_0']['attention']}
  run_layer = lambda x, m: layer.apply(layer_params, x, m, True)
  run_attention = lambda x, m: attention.apply(attention_params, x, x, x,
                                               mask=m)
  in_groups = lambda f: lambda x, m: jax.lax.map(
      lambda a: f(*a), (x, key_mask), batch_size=group)
  encoding = jax.jit(lambda p, o: planner.apply(
      {'params': p}, o, method=Planner.encode))(params, observation)
  a = planner.action_space.dim
  fns = {
      'encode (in groups)': (lambda p, o: planner.apply(
          {'params': p}, o, method=Planner.encode), (params, observation)),
      'encode (whole batch at once)': (lambda p, o: planner.apply(
          {'params': p}, o, True, method=Planner.encode_at_once),
                                       (params, observation)),
      'token budget': (lambda o: token_budget.apply_token_budget(
          o, e.max_tokens, tokenizer).tokens, (observation,)),
      'embedding': (lambda o: embed.apply(
          {'params': params['encoder']}, o.tokens, o.types, o.mask)[0],
                    (budgeted,)),
      'encoder layer (at once)': (run_layer, (x, key_mask)),
      'encoder layer (in groups)': (in_groups(run_layer), (x, key_mask)),
      'attention (at once)': (run_attention, (x, key_mask)),
      'attention (in groups)': (in_groups(run_attention), (x, key_mask)),
      'route encoder': (lambda o: planner.apply(
          {'params': params}, o.route, o.route_mask,
          method=lambda m, r, rm: m.route_encoder(r, rm)), (observation,)),
      'decoder call': (lambda p, en, x, t: planner.apply(
          {'params': p}, en, x, t, method=Planner.decode_network),
                       (params, encoding, jnp.zeros((batch, a)),
                        jnp.ones((batch,)))),
  }
  times = interleaved_ms({n: (jax.jit(f), fa) for n, (f, fa) in fns.items()},
                         runs)
  return {'model': size, 'batch': batch, 'group': group,
          'max_tokens': max_tokens,
          'num_layers': e.num_layers, 'runs': runs,
          'load_average': os.getloadavg()[0],
          'parts': {n: {'min_ms': round(t[0], 3), 'median_ms': round(t[1], 3)}
                    for n, t in times.items()}}


def print_breakdowns(breakdowns: list) -> None:
  """Per size: each part's min ms at every batch and its growth against
  batch 1 (64x the work: 64 would be linear)."""
  for size in dict.fromkeys(b['model'] for b in breakdowns):
    mine = [b for b in breakdowns if b['model'] == size]
    first = mine[0]
    loads = ', '.join(f"{b['load_average']:.1f}" for b in mine)
    print(f"\n{size}: the step's parts, min ms of {first['runs']} interleaved "
          f"runs (load average {loads}); "
          f"encoder layers: {first['num_layers']}, groups of "
          f"{first['group']}")
    print('| part | ' + ' | '.join(f"batch {b['batch']}" for b in mine) +
          ' | ' + ' | '.join(f"/ batch {first['batch']}" for b in mine[1:]) +
          ' |')
    print('|---' * (1 + 2 * len(mine) - 1) + '|')
    for part in first['parts']:
      ms = [b['parts'][part]['min_ms'] for b in mine]
      print(f'| {part} | ' + ' | '.join(f'{m:.2f}' for m in ms) + ' | ' +
            ' | '.join(f'{m / ms[0]:.1f}' for m in ms[1:]) + ' |')


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--runs', type=int, default=100)
  parser.add_argument('--sizes', default='paper,small')
  parser.add_argument('--batches', default='1,64')
  parser.add_argument('--max-tokens', type=int, default=-1,
                      help='encoder.max_tokens (token budget), -1: all 188')
  parser.add_argument('--samplers', default='all',
                      help='comma-separated indices into SAMPLERS (0: one-'
                      'step consistency ... 3: DPM-Solver), or all')
  parser.add_argument('--breakdown', action='store_true',
                      help='also time the parts of a step (embedding, one '
                      'encoder layer, its attention, route encoder, one '
                      'decoder call) and encode in groups against the '
                      'whole batch at once, interleaved, per size and batch')
  parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                           'planner_latency.json'))
  args = parser.parse_args()
  scenario, source = _scenario()
  tokenizer = tokenize.TokenizerConfig()
  static = tokenize.build_static(scenario, tokenizer)
  state = env.reset(scenario, PROTOCOL)
  rate = matmul_rate()
  # The paper encoder's largest matmul at batch 1 (189 tokens x width 256
  # -> FFN 1024): the rate attainable at the shapes a step really has.
  shape_rate = matmul_rate(189, 256, 1024)
  print(f'matmul rate: {rate / 1e9:.1f} GFLOP/s (float32, 1024^3); '
        f'{shape_rate / 1e9:.1f} GFLOP/s at 189 x 256 x 1024', flush=True)
  generative_config = generative.GenerativeConfig()
  rows, breakdowns = [], []
  for size in args.sizes.split(','):
    for batch in (int(b) for b in args.batches.split(',')):
      states = jax.tree.map(lambda a: jnp.broadcast_to(a, (batch,) + a.shape),
                            state)
      statics = jax.tree.map(
          lambda a: jnp.broadcast_to(a, (batch,) + np.shape(a)), static)
      tokenize_fn = jax.jit(lambda s, st: tokenize.tokenize(s, st, tokenizer))
      observation = tokenize_fn(states, statics)
      tokenize_ms = latency.median_ms(tokenize_fn, (states, statics), args.runs)
      tokenize_flops = compiled_flops(
          lambda s, st: tokenize.tokenize(s, st, tokenizer), states, statics)
      encoded = {}
      samplers = SAMPLERS if args.samplers == 'all' else [
          SAMPLERS[int(i)] for i in args.samplers.split(',')]
      if args.breakdown:
        breakdowns.append(breakdown(size, batch, observation, tokenizer,
                                    args.runs, args.max_tokens))
      for label, kind, policy_config, calls in samplers:
        config = planner_config.get_config(size)
        config.kind = kind
        config.encoder.max_tokens = args.max_tokens
        planner = make_planner(config, tokenizer)
        params = jax.jit(planner.init)(jax.random.key(0),
                                       example_observation((1,)))['params']
        encode = lambda p, o, planner=planner: planner.apply(
            {'params': p}, o, method=Planner.encode)
        # XLA counts the body of encode's loop over groups once: the FLOPs
        # are those of the same encoding computed at once.
        encode_at_once = lambda p, o, planner=planner: planner.apply(
            {'params': p}, o, True, method=Planner.encode_at_once)
        if kind not in encoded:  # the encoder is the same for every sampler
          encoded[kind] = (latency.median_ms(jax.jit(encode), (params, observation),
                                      args.runs),
                           compiled_flops(encode_at_once, params, observation))
        encode_ms, encode_flops = encoded[kind]
        encoding = jax.jit(encode)(params, observation)
        rng = jax.random.key(1)

        def sample(p, o, e, r, planner=planner, policy_config=policy_config):
          # What a step adds to encode: the sampler and the choice.
          normalized = sample_from_encoding(planner, p, e, r,
                                            generative_config, policy_config)
          return choose_action(planner, o, normalized, policy_config).data

        def one_call(p, e, x, t, planner=planner):
          return planner.apply({'params': p}, e, x, t,
                               method=Planner.decode_network)

        sample_ms = latency.median_ms(jax.jit(sample),
                               (params, observation, encoding, rng), args.runs)
        x = jnp.zeros((batch, policy_config.num_candidates,
                       planner.action_space.dim), jnp.float32)
        t = jnp.ones((batch, policy_config.num_candidates), jnp.float32)
        # The candidates' scoring is counted too (a few MFLOP at most).
        sample_flops = (calls * compiled_flops(one_call, params, encoding, x, t)
                        + compiled_flops(
                            lambda o, n, planner=planner, c=policy_config:
                            choose_action(planner, o, n, c).data,
                            observation, x))
        step_fn = latency.make_step_fn(planner, policy_config,
                                       generative_config, tokenizer)
        step_ms = latency.median_ms(step_fn, (params, states, statics, rng),
                             args.runs)
        flops = tokenize_flops + encode_flops + sample_flops
        floor_ms = 1e3 * flops / rate
        rows.append({
            'model': size, 'sampler': label, 'batch': batch,
            'max_tokens': args.max_tokens, 'decoder_calls': calls,
            'tokenize_ms': round(tokenize_ms, 3),
            'encode_ms': round(encode_ms, 3),
            'sample_ms': round(sample_ms, 3), 'median_ms': round(step_ms, 3),
            'flops': flops, 'encode_flops': encode_flops,
            'sample_flops': sample_flops,
            'floor_ms': round(floor_ms, 3),
            'floor_ms_at_step_shapes': round(1e3 * flops / shape_rate, 3),
            'runs': args.runs, 'load_average': os.getloadavg()[0]})
        print(rows[-1], flush=True)

  print(f'\n{source} scenario; jax {jax.__version__}; {os.cpu_count()} CPU '
        f'cores (shared, load average now {os.getloadavg()[0]:.1f}); median '
        f'of {args.runs} runs; matmul '
        f'{rate / 1e9:.1f} GFLOP/s (1024^3), {shape_rate / 1e9:.1f} '
        'GFLOP/s (189 x 256 x 1024)')
  print('| model | sampler | batch | tokenize ms | encode ms | sample ms | '
        'step ms | GFLOP | floor ms | step / floor | / one-step |')
  print('|---|---|---|---|---|---|---|---|---|---|---|')
  for r in rows:
    same = [b for b in rows if b['model'] == r['model'] and
            b['batch'] == r['batch']]
    base = next((b for b in same if b['sampler'] == SAMPLERS[0][0]), same[0])
    print(f"| {r['model']} | {r['sampler']} | {r['batch']} | "
          f"{r['tokenize_ms']:.2f} | {r['encode_ms']:.2f} | "
          f"{r['sample_ms']:.2f} | {r['median_ms']:.2f} | "
          f"{r['flops'] / 1e9:.2f} | {r['floor_ms']:.2f} | "
          f"{r['median_ms'] / r['floor_ms']:.2f} | "
          f"{r['median_ms'] / base['median_ms']:.2f} |")
  print_breakdowns(breakdowns)
  write_results(args.out, {
      'source': source, 'jax': jax.__version__, 'cpu_count': os.cpu_count(),
      'matmul_flops_per_s': rate,
      'matmul_flops_per_s_189x256x1024': shape_rate, 'rows': rows,
      'breakdown': breakdowns})


if __name__ == '__main__':
  main()
