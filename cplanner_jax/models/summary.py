"""Parameter counts and FLOPs of the planner networks, per kind.

    python -m cplanner_jax.models.summary [--size paper|small|tiny] [--json]

For each kind ('consistency', 'diffusion', 'mlp', 'plant') it prints the
parameters of the encoder, the route encoder and the decoder (or head), and
the FLOPs of one planning step at batch 1 from XLA's cost analysis of the
compiled functions: `encode`, one decoder call (`decode_network` or
`regress`), and the two together in one jitted function. Nothing is
initialised: shapes come from `jax.eval_shape`, and the functions are
lowered on `ShapeDtypeStruct`s. XLA counts a multiply-add as 2 FLOPs; the
count is the backend's (CPU here), after its fusions.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

import jax
import jax.numpy as jnp

from cplanner_jax.configs import planner as planner_config
from cplanner_jax.models.planner import GENERATIVE_KINDS
from cplanner_jax.models.planner import Planner
from cplanner_jax.models.planner import example_observation
from cplanner_jax.models.planner import make_planner

COMPONENTS = ('encoder', 'route_encoder', 'decoder')


def count(tree: Any) -> int:
  """Number of scalars in a pytree of arrays or shape structs."""
  return sum(math.prod(leaf.shape) for leaf in jax.tree.leaves(tree))


def param_shapes(planner: Planner, batch_shape=(1,)) -> Any:
  """The planner's `params` as `ShapeDtypeStruct`s (nothing computed)."""
  variables = jax.eval_shape(planner.init, jax.random.key(0),
                             example_observation(batch_shape))
  return variables['params']


def parameter_counts(config) -> dict[str, int]:
  """`{encoder, route_encoder, decoder, total}` parameter counts."""
  params = param_shapes(make_planner(config))
  counts = {name: count(params[name]) for name in COMPONENTS}
  counts['total'] = count(params)
  return counts


def compiled_flops(fn, *args) -> float:
  """FLOPs of `jax.jit(fn)(*args)` from XLA's cost analysis. A `lax.scan`
  or while loop's body is counted once, whatever its trip count: count a
  loop's calls separately."""
  analysis = jax.jit(fn).lower(*args).compile().cost_analysis()
  # A dict in recent jax; a list with one dict per program in older ones.
  if isinstance(analysis, (list, tuple)):
    analysis = analysis[0] if analysis else {}
  return float((analysis or {}).get('flops', float('nan')))


def planning_step_flops(config, batch: int = 1) -> dict[str, float]:
  """FLOPs of `encode`, one decoder call, and both in one function."""
  planner = make_planner(config)
  params = param_shapes(planner, (batch,))
  observation = jax.eval_shape(lambda: example_observation((batch,)))
  encoding = jax.eval_shape(
      lambda p, o: planner.apply({'params': p}, o, method=Planner.encode),
      params, observation)
  a = planner.action_space.dim
  x = jax.ShapeDtypeStruct((batch, a), jnp.float32)
  t = jax.ShapeDtypeStruct((batch,), jnp.float32)

  def encode(p, o):  # Planner.encode's loop body would be counted once
    return planner.apply({'params': p}, o, True,
                         method=Planner.encode_at_once)

  if planner.kind in GENERATIVE_KINDS:
    def decode(p, e, x, t):
      return planner.apply({'params': p}, e, x, t,
                           method=Planner.decode_network)

    def step(p, o, x, t):
      return decode(p, encode(p, o), x, t)

    decode_args, step_args = (params, encoding, x, t), (params, observation,
                                                         x, t)
  else:
    def decode(p, e):
      return planner.apply({'params': p}, e, method=Planner.regress)

    def step(p, o):
      return decode(p, encode(p, o))

    decode_args, step_args = (params, encoding), (params, observation)
  return {'encode': compiled_flops(encode, params, observation),
          'decode': compiled_flops(decode, *decode_args),
          'step': compiled_flops(step, *step_args)}


def summarize(size: str) -> dict[str, dict[str, float]]:
  """Per kind: parameter counts and planning-step FLOPs at batch 1."""
  out = {}
  for kind in planner_config.KINDS:
    config = planner_config.get_config(size)
    config.kind = kind
    out[kind] = {**parameter_counts(config),
                 **{f'flops_{k}': v
                    for k, v in planning_step_flops(config).items()}}
  return out


def _format(summary: dict[str, dict[str, float]], size: str) -> str:
  columns = ('encoder', 'route_encoder', 'decoder', 'total', 'flops_encode',
             'flops_decode', 'flops_step')
  header = ('kind', 'encoder', 'route enc', 'decoder', 'params',
            'MFLOP enc', 'MFLOP dec', 'MFLOP step')
  rows = [header]
  for kind, values in summary.items():
    row = [kind]
    for name in columns:
      value = values[name]
      row.append(f'{value / 1e6:.2f}' if name.startswith('flops')
                 else f'{int(value):,}')
    rows.append(tuple(row))
  widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
  lines = [f'planner size {size!r}: parameters and FLOPs of one planning '
           'step (encode + one decoder call), batch 1']
  for r in rows:
    lines.append('  '.join(c.rjust(w) if i else c.ljust(w)
                           for i, (c, w) in enumerate(zip(r, widths))))
  return '\n'.join(lines)


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
  parser.add_argument('--size', default='paper',
                      choices=planner_config.SIZES)
  parser.add_argument('--json', action='store_true',
                      help='print the numbers as JSON')
  args = parser.parse_args(argv)
  summary = summarize(args.size)
  print(json.dumps(summary, indent=2) if args.json
        else _format(summary, args.size))


if __name__ == '__main__':
  main()
