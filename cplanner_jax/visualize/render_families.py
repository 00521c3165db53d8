"""Renders one generated scenario per family (the pictures in docs/).

    python -m cplanner_jax.visualize.render_families --out docs/scenarios

Each picture shows the roadgraph by type (road edges black, medians brown,
lane centres dashed grey, bike lanes dotted green, lines white/yellow,
crosswalks blue, stop signs red dots), objects at the current frame as boxes
(SDC red, key actors with a yellow outline) and the logged future paths (SDC
thick red).
"""

import argparse
import pathlib

from cplanner_jax.scenarios import families, generate
from cplanner_jax.visualize import scene


def main(argv=None):
  parser = argparse.ArgumentParser()
  parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path(
      'docs/scenarios'))
  parser.add_argument('--seed', type=int, default=0)
  args = parser.parse_args(argv)
  config = generate.load_config()
  args.out.mkdir(parents=True, exist_ok=True)
  for index, family in enumerate(families.FAMILIES):
    mode = families.MODES[family][0]
    scenario, _ = generate.generate_one(family, 'train', args.seed, index,
                                        config, mode=mode)
    path = args.out / f'{family}.png'
    scene.save_scenario_png(scenario, path, title=f'{family} ({mode})',
                            size=5.0, dpi=110, radius=40.0)
    print(path, path.stat().st_size, 'bytes')


if __name__ == '__main__':
  main()
