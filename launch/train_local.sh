#!/usr/bin/env bash
# Runs one training job as N processes on this machine, joined by
# jax.distributed (each process reads its own shard of the data; process 0
# writes the logs). Usage:
#   launch/train_local.sh N --config configs/demo.py --workdir runs/demo [...]
# The same command line as `python -m cplanner_jax.train`; restarting it
# resumes from the workdir's latest checkpoint. On a CPU machine each
# process gets an equal share of the cores' devices (one device each).
set -euo pipefail
cd "$(dirname "$0")/.."
num=${1:?usage: launch/train_local.sh N --config FILE --workdir DIR [...]}
shift
py=${PYTHON:-.venv/bin/python}
port=${CPLANNER_PORT:-$("$py" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')}
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true' INT TERM
for ((i = 0; i < num; i++)); do
  CPLANNER_COORDINATOR="127.0.0.1:$port" CPLANNER_NUM_PROCESSES="$num" \
  CPLANNER_PROCESS_ID="$i" "$py" -m cplanner_jax.train "$@" &
  pids+=($!)
done
status=0
for pid in "${pids[@]}"; do wait "$pid" || status=$?; done
exit "$status"
