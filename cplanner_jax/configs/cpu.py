"""The CPU budget of the reproduction table: each method trained in at most
25 minutes on 2 CPU cores.

    python -m cplanner_jax.train --config configs/cpu.py --workdir runs/cpu_consistency
    python -m cplanner_jax.train --config configs/cpu.py:diffusion \
        --workdir runs/cpu_diffusion           # and :mlp, :plant

The demo's planner, data and selection split (`configs/demo.py`: the small
planner, batches of 64 scenarios x 4 frames from 4,000 generated training
scenarios, checkpoints selected on the 200-scenario selection split), run
for longer: STEPS steps (twice the demo's, about 37 passes over the split),
validated every quarter of the run. One step count for every method, so
that the table compares methods at one budget. Sized from steps measured on
shared cores (one run each, so ratios only): 64 x 4 samples half perturbed
at 4.6 times the former demo's 63 ms step (about 0.29 s idle, 12 minutes for
the steps); MLP 0.6 and diffusion 1-2.2 times the consistency step (the 2.2
with another job beside it). With about 5 minutes of dataset build,
compilation and 4 validations of 200 scenarios, that is about 17 minutes
for consistency and for diffusion at the consistency's step, and about 31
for diffusion if the 2.2 holds on idle cores: time the first 100 steps of
`:diffusion` (the progress bar's samples/s) before a full table.
"""

from cplanner_jax.configs import demo

STEPS = 2400


def get_config(kind: str = 'consistency'):
  config = demo.get_config(kind or 'consistency')
  config.num_train_steps = STEPS
  config.eval_every = STEPS // 4
  config.checkpoint_every = STEPS // 8
  return config
