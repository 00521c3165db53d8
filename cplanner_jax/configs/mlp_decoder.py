"""The paper's ablation: the same encoder and route feature, an MLP head.

    python -m cplanner_jax.train --config configs/mlp_decoder.py \
        --workdir runs/mlp_decoder

Identical data, steps and schedule to `consistency_planner.py`; an L1
regression of the normalised expert step.
"""

from cplanner_jax.configs import training


def get_config():
  return training.get_config('mlp', 'paper')
