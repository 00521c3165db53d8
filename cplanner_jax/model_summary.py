"""Parameter counts and FLOPs of the planner networks, per kind.

    python -m cplanner_jax.model_summary [--size paper|small|tiny] [--json]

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

from cplanner_jax.configs import planner as planner_config
from cplanner_jax.models.summary import parameter_counts
from cplanner_jax.models.summary import planning_step_flops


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
