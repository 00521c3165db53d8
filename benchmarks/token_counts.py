"""How many of the 188 token slots are valid per planning step?

    .venv/bin/python benchmarks/token_counts.py [--num 200] [--workers 2]
        [--data 'DIR/validation.tfrecord@K']

Rolls out the expert SDC under the planning protocol (IDM agents) on
generated validation scenarios and on the real WOMD records (../shared,
skipped when absent), tokenizes every step (default layout) and counts the
valid road, route and neighbour tokens. This sizes `encoder.max_tokens`.
Prints a table of percentiles and writes benchmarks/results/token_counts.json.
"""

import argparse
import pathlib
import sys

import jax
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax import tokenize  # noqa: E402
from cplanner_jax.data import datatypes, reader  # noqa: E402
from cplanner_jax.scenarios import generate  # noqa: E402
from cplanner_jax.sim import dynamics, env  # noqa: E402
from cplanner_jax.sim.agents import expert  # noqa: E402
from cplanner_jax.sim.config import PROTOCOL  # noqa: E402

WOMD = ROOT.parent / 'shared' / 'data' / 'womd'
REAL = ('motion_data_one_example.tfrecord', 'motion_data_one_scenario.tfrecord',
        'womd_scenario_input.tfrecord')
PERCENTILES = (5, 50, 95, 100)


def _counter(config: tokenize.TokenizerConfig):
  policy = expert.make_expert_policy(dynamics.get_dynamics(PROTOCOL.dynamics))
  groups = {'road': slice(0, config.num_road_tokens),
            'route': slice(config.num_road_tokens,
                           config.num_road_tokens + config.num_route_tokens),
            'neighbours': slice(config.num_road_tokens +
                                config.num_route_tokens, -1)}

  @jax.jit
  def count(scenario, static):
    out = env.rollout(
        env.reset(scenario, PROTOCOL), policy=policy, params=None,
        rng=jax.random.PRNGKey(0), config=PROTOCOL,
        metrics_fn=lambda s: tokenize.tokenize(s, static, config).mask)
    mask = out.metrics  # [81, 188]
    return {'all': mask.sum(-1),
            **{k: mask[:, g].sum(-1) for k, g in groups.items()}}

  return count


def _table(name: str, counts: dict) -> dict:
  return {k: {f'p{q}': float(np.percentile(v, q)) for q in PERCENTILES}
          for k, v in counts.items()} | {'steps': int(len(counts['all']))}


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--num', type=int, default=200)
  parser.add_argument('--seed', type=int, default=0)
  parser.add_argument('--workers', type=int, default=2)
  parser.add_argument('--data', default=None)
  parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                           'token_counts.json'))
  args = parser.parse_args()
  config = tokenize.TokenizerConfig()
  count = _counter(config)
  if args.data:
    generated = list(reader.read_scenarios(args.data))[:args.num]
  else:
    generated = [s for s, _ in generate.generate(
        'validation', args.num, args.seed, generate.load_config(),
        args.workers)]
  sources = {f'generated (n={len(generated)})': generated}
  for name in REAL:
    if (WOMD / name).exists():
      sources[f'WOMD {name}'] = list(reader.read_scenarios(str(WOMD / name)))
  results = {}
  for name, scenarios in sources.items():
    counts = {}
    for scenario in scenarios:
      out = jax.device_get(count(scenario, tokenize.build_static(scenario,
                                                                config)))
      for k, v in out.items():
        counts.setdefault(k, []).extend(np.asarray(v).tolist())
    results[name] = _table(name, counts)
  print(f'valid token slots per step (of {config.num_tokens}; expert SDC, '
        'IDM agents, every step 10..90), p5 / p50 / p95 / max')
  print('| source | steps | all | road (40) | route (20) | neighbours (127) |')
  print('|---|---|---|---|---|---|')
  for name, r in results.items():
    cell = lambda k: ' / '.join(f'{r[k][f"p{q}"]:.0f}' for q in PERCENTILES)
    print(f'| {name} | {r["steps"]} | {cell("all")} | {cell("road")} | '
          f'{cell("route")} | {cell("neighbours")} |')
  write_results(args.out, results)


if __name__ == '__main__':
  main()
