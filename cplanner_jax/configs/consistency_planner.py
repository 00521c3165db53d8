"""ConsistencyPlanner at the paper's size and schedule (docs/PAPER.md).

    python -m cplanner_jax.train --config configs/consistency_planner.py \
        --workdir runs/consistency_planner \
        --config.data.train_path='PATH/training.tfrecord@1000'

Paper-size encoder and DiT decoder, the L1 ('recon') consistency loss on the
Karras schedule (half the samples at t = T, `generative.recon`), at the
paper's peak lr 2e-4 for 20 epochs of WOMD's 487k training scenarios, with
AdamW on a warm-up + cosine schedule (the paper's Adam + OneCycleLR:
`--config.optimizer.schedule=onecycle --config.optimizer.weight_decay=0`). Sized for GPUs or TPUs; on 2 CPU cores it runs at a few
samples per second (`benchmarks/train_throughput.py`).
"""

from cplanner_jax.configs import training


def get_config():
  return training.get_config('consistency', 'paper')
