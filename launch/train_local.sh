#!/usr/bin/env bash
# Runs one training job as N processes on this machine (each process reads
# its own shard of the data; process 0 writes the logs). Usage:
#   launch/train_local.sh N --config configs/demo.py --workdir runs/demo [...]
# The same command line as `python -m cplanner_jax.train`; restarting it
# resumes from the workdir's latest checkpoint.
set -euo pipefail
num=${1:?usage: launch/train_local.sh N --config FILE --workdir DIR [...]}
shift
exec "$(dirname "$0")/local.sh" "$num" cplanner_jax.train "$@"
