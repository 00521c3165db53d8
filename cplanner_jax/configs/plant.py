"""The PlanT-style baseline: regression from the CLS feature (GRU head).

    python -m cplanner_jax.train --config configs/plant.py \
        --workdir runs/plant

Identical data, steps and schedule to `consistency_planner.py`; PlanT's L1
waypoint loss.
"""

from cplanner_jax.configs import training


def get_config():
  return training.get_config('plant', 'paper')
