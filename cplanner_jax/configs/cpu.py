"""A longer CPU budget: each method trained in at most 25 minutes on 2 CPU
cores.

    python -m cplanner_jax.train --config configs/cpu.py --workdir runs/cpu_consistency
    python -m cplanner_jax.train --config configs/cpu.py:diffusion \
        --workdir runs/cpu_diffusion           # and :mlp, :plant

The demo's planner, data and selection split (`configs/demo.py`: the small
planner, batches of 64 scenarios x 1 frame from 4,000 generated training
scenarios, every sample aggregated, checkpoints selected
on the 200-scenario selection split), run for longer: STEPS steps, validated
every quarter of the run. One step count for every method, so that a table
compares methods at one budget.

STEPS is sized from the demo's measured run, not timed end to end: the
consistency demo's 1,200 steps took 958 s with aggregation beside a test
run, so 1,600 steps take about 21-22 minutes. The reproduction table
(`docs/results/reproduction.md`) is trained at the demo budget, which is
within the same 25 minutes; not all its curves flatten by step 1,200
(`docs/results/aggregation.md`). Consistency runs of 2,400 steps (1,158-
1,251 s here beside evaluations) flatten, at OR 0.00 ± 0.00 and CR 4.82 ±
0.23 over three seeds (`docs/results/reproduction.md`, "A longer budget");
STEPS stays until the other methods are measured at that length.
"""

from cplanner_jax.configs import demo

STEPS = 1600


def get_config(kind: str = 'consistency'):
  config = demo.get_config(kind or 'consistency')
  config.num_train_steps = STEPS
  config.eval_every = STEPS // 4
  config.checkpoint_every = STEPS // 8
  return config
