"""Which parameters the training gradient is made of: per-parameter norms.

    .venv/bin/python benchmarks/gradient_norms.py [--kind consistency]
        [--checkpoint runs/demo_consistency_seed0] [--batches 4] [--top 12]

Builds the demo trainer (`configs/demo.py:<kind>`, its training split and
sample recipe), draws `--batches` training batches and takes the gradient
of the trainer's loss (`train.losses.planner_loss`) at the initial
parameters of `--seed`, or at a workdir's EMA parameters with
`--checkpoint`. Prints the total gradient norm per batch and the
parameters with the largest norms (mean over the batches, and each one's
share of the squared total), and writes
benchmarks/results/gradient_norms.json. A parameter that holds most of
the norm is what the clipped update mostly moves (docs/training_recipe.md,
"Route embedding"). Trains nothing.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

import jax
import numpy as np
import optax

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax.configs import demo  # noqa: E402
from cplanner_jax.planning import checkpoint as ckpt  # noqa: E402
from cplanner_jax.train import loader as loader_lib  # noqa: E402
from cplanner_jax.train import losses  # noqa: E402
from cplanner_jax.train import samples as samples_lib  # noqa: E402
from cplanner_jax.train import trainer as trainer_lib  # noqa: E402


def gradient_norms(trainer: trainer_lib.Trainer, params, batch, rng
                   ) -> tuple[float, dict[str, float]]:
  """(total norm, {parameter path: norm}) of one batch's loss gradient."""
  k_samples, k_loss = jax.random.split(rng)
  samples = samples_lib.make_samples(batch, k_samples, trainer.samples, None)

  def loss_fn(p):
    return losses.planner_loss(trainer.planner, trainer.generative, p,
                               samples, k_loss, step=0, target_params=params,
                               teacher=None)

  grads, _ = jax.grad(loss_fn, has_aux=True)(params)
  per_leaf = {jax.tree_util.keystr(path): float(np.linalg.norm(leaf))
              for path, leaf in jax.tree_util.tree_flatten_with_path(grads)[0]}
  return float(optax.tree.norm(grads)), per_leaf


def main(argv=None) -> None:
  parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
  parser.add_argument('--kind', default='consistency')
  parser.add_argument('--checkpoint', default='',
                      help='a training workdir (its EMA parameters)')
  parser.add_argument('--seed', type=int, default=0,
                      help='initialisation and data seed')
  parser.add_argument('--batches', type=int, default=4)
  parser.add_argument('--top', type=int, default=12)
  parser.add_argument('--out', default='benchmarks/results/gradient_norms.json')
  args = parser.parse_args(argv)

  config = demo.get_config(args.kind)
  config.seed = args.seed
  # The gradient of log-replay and perturbed samples: an aggregated one
  # would first need a rollout of the planner being measured.
  config.data.aggregation.frames = 0
  trainer = trainer_lib.Trainer(config, '/dev/null')
  # As `train` does: the dataset, and the action standardisation fitted
  # on it, before the parameters.
  builder = trainer.prepare_data()
  if args.checkpoint:
    _, params, _ = ckpt.load_planner(args.checkpoint, '--checkpoint')
  else:
    params = trainer.init_state().params
  loader = loader_lib.make_loader(builder, 'train',
                                  batch_size=int(config.batch_size),
                                  seed=args.seed)
  totals, leaves = [], []
  for i in range(args.batches):
    total, per_leaf = gradient_norms(
        trainer, params, trainer.global_batch(next(loader)),
        jax.random.PRNGKey(args.seed * 1000 + i))
    totals.append(total)
    leaves.append(per_leaf)
  names = list(leaves[0])
  mean_norm = {n: float(np.mean([l[n] for l in leaves])) for n in names}
  share = {n: float(np.mean([l[n] ** 2 / t ** 2
                             for l, t in zip(leaves, totals)]))
           for n in names}
  ranked = sorted(names, key=mean_norm.get, reverse=True)[:args.top]
  where = args.checkpoint or f'initialisation, seed {args.seed}'
  print(f'{args.kind} at {where}: total gradient norm per batch '
        + ', '.join(f'{t:.4g}' for t in totals))
  print('\n| parameter | norm (mean) | share of the squared total |')
  print('|---|---|---|')
  for n in ranked:
    print(f'| {n} | {mean_norm[n]:.4g} | {100 * share[n]:.1f} % |')
  write_results(args.out, {
      'kind': args.kind, 'checkpoint': args.checkpoint, 'seed': args.seed,
      'batch_size': int(config.batch_size), 'total_norms': totals,
      'top': [{'parameter': n, 'norm': mean_norm[n], 'share': share[n]}
              for n in ranked]})


if __name__ == '__main__':
  main()
