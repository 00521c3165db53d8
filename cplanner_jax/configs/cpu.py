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

STEPS is measured, not projected. At 2,400 steps 8 of the 9 runs of the
reproduction table (three methods x three training seeds) have a flat
closed-loop validation curve by `benchmarks/validation_curve.py`'s rule;
the ninth (diffusion, seed 2) last changed OR by -0.5 ± 0.5. On the shared
2-core machine the runs took: consistency 1,158-1,251 s and MLP 834-954 s,
most beside evaluations, diffusion 1,088 and 1,345 s, and 1,906 s for a run
that shared the cores with a DPM-10 evaluation for a third of it: the one
run over 25 minutes. Every run's time: `docs/results/reproduction.md`.
The reproduction table (`configs/reproduce.py`) is trained at this budget.
"""

from cplanner_jax.configs import demo

STEPS = 2400


def get_config(kind: str = 'consistency'):
  config = demo.get_config(kind or 'consistency')
  config.num_train_steps = STEPS
  config.eval_every = STEPS // 4
  config.checkpoint_every = STEPS // 8
  return config
