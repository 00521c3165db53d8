"""ConsistencyPlanner at the paper's size and schedule (PAPER.md).

    python -m cplanner_jax.train --config configs/consistency_planner.py \
        --workdir runs/consistency_planner \
        --config.data.train_path='PATH/training.tfrecord@1000'

Paper-size encoder and DiT decoder, the L1 ('recon') consistency loss on the
Karras schedule, Adam + OneCycleLR at 2e-4 for 20 epochs of WOMD's 487k
training scenarios. Sized for GPUs or TPUs; on 2 CPU cores it runs at a few
samples per second (`benchmarks/train_throughput.py`).
"""

from cplanner_jax.configs import training


def get_config():
  return training.get_config('consistency', 'paper')
