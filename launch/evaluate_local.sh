#!/usr/bin/env bash
# Runs one evaluation as N processes on this machine: each reads its own
# shards of `config.data.path`, process 0 gathers the rows and writes the
# outputs. Usage:
#   launch/evaluate_local.sh N --config configs/evaluate.py [...]
# The same command line as `python -m cplanner_jax.evaluate`; restarting it
# resumes after the rows already written.
set -euo pipefail
num=${1:?usage: launch/evaluate_local.sh N --config FILE [...]}
shift
exec "$(dirname "$0")/local.sh" "$num" cplanner_jax.evaluate "$@"
