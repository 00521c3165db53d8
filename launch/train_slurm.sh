#!/usr/bin/env bash
# SLURM training: one task per node, each driving every GPU of its node
# (`cli.slurm_local_device_ids`), joined by jax.distributed, which reads
# SLURM's environment. Submit from the repository root (docs/slurm.md):
#   sbatch --nodes=4 --gpus-per-node=8 \
#       launch/train_slurm.sh --config configs/consistency_planner.py \
#       --workdir /shared/runs/consistency_planner \
#       --config.data.train_path='/shared/womd/training.tfrecord@1000'
# PYTHON=/path/to/python picks the interpreter (default: .venv/bin/python
# of the repository). The workdir and data must be on a filesystem every
# node sees. Resubmitting the same command resumes from the workdir's
# latest checkpoint.
#SBATCH --job-name=cplanner-train
#SBATCH --ntasks-per-node=1
#SBATCH --exclusive
#SBATCH --output=cplanner-train-%j.out
set -euo pipefail
# sbatch runs a copy of this script from its spool directory: the
# repository is where the job was submitted from.
root=${SLURM_SUBMIT_DIR:-$(dirname "$0")/..}
cd "$root"
if [[ ! -d cplanner_jax ]]; then
  echo "train_slurm.sh: $root is not the repository root (no cplanner_jax/);" \
       "submit from the repository root: cd REPO && sbatch launch/train_slurm.sh ..." >&2
  exit 2
fi
py=${PYTHON:-.venv/bin/python}
if ! command -v "$py" >/dev/null; then
  echo "train_slurm.sh: no Python at PYTHON=$py (relative to $root);" \
       "set PYTHON to the interpreter that has cplanner_jax installed" >&2
  exit 2
fi
srun --kill-on-bad-exit=1 "$py" -m cplanner_jax.train "$@"
