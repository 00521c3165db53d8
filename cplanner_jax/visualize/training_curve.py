"""A training run's curve: loss and closed-loop OR / CR / PR against steps.

    python -m cplanner_jax.visualize.training_curve runs/demo \
        --out docs/demo_training_curve.png

Reads the workdir's `metrics.jsonl` (written by the trainer).
"""

from __future__ import annotations

import argparse
import json
import pathlib
import sys

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402  pylint: disable=g-import-not-at-top


def read_metrics(workdir: pathlib.Path) -> tuple[list[dict], list[dict]]:
  """(train rows, validation rows) of `workdir/metrics.jsonl`; a resumed
  run's repeated steps keep their last row."""
  path = workdir / 'metrics.jsonl'
  if not path.exists():
    raise FileNotFoundError(f'{path}: no metrics (not a training workdir?)')
  rows = {}
  for line in path.read_text().splitlines():
    row = json.loads(line)
    rows[(row['kind'], row['step'])] = row
  ordered = sorted(rows.values(), key=lambda r: r['step'])
  return ([r for r in ordered if r['kind'] == 'train'],
          [r for r in ordered if r['kind'] == 'validation'])


def figure(workdir: pathlib.Path, title: str = ''):
  """The figure of `workdir`'s curve: the training loss (left) and one line
  per closed-loop rate (right); the caller closes it."""
  train, validation = read_metrics(workdir)
  fig, (ax_loss, ax_val) = plt.subplots(1, 2, figsize=(10, 3.6))
  ax_loss.plot([r['step'] for r in train], [r['loss'] for r in train],
               color='tab:blue')
  ax_loss.set_xlabel('step')
  ax_loss.set_ylabel('training loss')
  ax_loss.set_yscale('log')
  ax_loss.grid(alpha=0.3)
  for key, color in (('CR', 'tab:red'), ('OR', 'tab:orange'),
                     ('PR', 'tab:green')):
    ax_val.plot([r['step'] for r in validation],
                [r[key] for r in validation], marker='o', color=color,
                label=key)
  ax_val.set_xlabel('step')
  ax_val.set_ylabel('closed loop (%)')
  ax_val.grid(alpha=0.3)
  ax_val.legend()
  fig.suptitle(title or f'training run {workdir.name}')
  fig.tight_layout()
  return fig


def plot(workdir: pathlib.Path, out: pathlib.Path, title: str = '') -> None:
  """Writes `workdir`'s curve to the PNG `out`."""
  fig = figure(workdir, title)
  out.parent.mkdir(parents=True, exist_ok=True)
  fig.savefig(out, dpi=110)
  plt.close(fig)


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  parser.add_argument('workdir', type=pathlib.Path)
  parser.add_argument('--out', type=pathlib.Path, required=True)
  parser.add_argument('--title', default='')
  args = parser.parse_args(argv)
  try:
    plot(args.workdir, args.out, args.title)
  except FileNotFoundError as error:
    raise SystemExit(f'training_curve: {error}') from None
  print(f'wrote {args.out}')
  return 0


if __name__ == '__main__':
  sys.exit(main())
