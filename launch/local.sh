#!/usr/bin/env bash
# Runs one job as N processes on this machine, joined by jax.distributed
# (`cplanner_jax.cli.initialize_distributed`). Usage:
#   launch/local.sh N MODULE [args...]
# e.g. launch/local.sh 2 cplanner_jax.evaluate --config configs/evaluate.py
# On a CPU machine each process gets an equal share of the cores' devices
# (one device each).
set -euo pipefail
cd "$(dirname "$0")/.."
num=${1:?usage: launch/local.sh N MODULE [args...]}
module=${2:?usage: launch/local.sh N MODULE [args...]}
shift 2
py=${PYTHON:-.venv/bin/python}
port=${CPLANNER_PORT:-$("$py" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')}
pids=()
trap 'kill "${pids[@]}" 2>/dev/null || true' INT TERM
for ((i = 0; i < num; i++)); do
  CPLANNER_COORDINATOR="127.0.0.1:$port" CPLANNER_NUM_PROCESSES="$num" \
  CPLANNER_PROCESS_ID="$i" "$py" -m "$module" "$@" &
  pids+=($!)
done
status=0
for pid in "${pids[@]}"; do wait "$pid" || status=$?; done
exit "$status"
