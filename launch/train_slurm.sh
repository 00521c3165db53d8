#!/usr/bin/env bash
# SLURM multi-node training: one task per node (each task drives all of its
# node's GPUs), joined by jax.distributed, which reads SLURM's environment.
#   sbatch --nodes=4 --ntasks-per-node=1 --gpus-per-node=8 \
#       launch/train_slurm.sh --config configs/consistency_planner.py \
#       --workdir /shared/runs/consistency_planner \
#       --config.data.train_path='/shared/womd/training.tfrecord@1000'
# The workdir and data must be on a filesystem every node sees. Resubmitting
# the same command resumes from the workdir's latest checkpoint.
#SBATCH --job-name=cplanner-train
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --output=cplanner-train-%j.out
set -euo pipefail
cd "${SLURM_SUBMIT_DIR:-$(dirname "$0")/..}"
py=${PYTHON:-.venv/bin/python}
srun --kill-on-bad-exit=1 "$py" -m cplanner_jax.train "$@"
