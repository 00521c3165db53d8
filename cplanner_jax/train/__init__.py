"""Training: the TFDS dataset, in-graph samples, losses and the trainer.

    python -m cplanner_jax.train --config configs/demo.py --workdir runs/demo

Data flows `dataset` (TFDS builder over reader paths) -> `loader` (grain)
-> `samples` (frames tokenized inside the jitted step) -> `losses` ->
`trainer` (optimiser, EMA, checkpoints, closed-loop validation).
"""

from cplanner_jax.planning.checkpoint import load_planner
from cplanner_jax.train.trainer import TrainingDivergedError
from cplanner_jax.train.trainer import train
