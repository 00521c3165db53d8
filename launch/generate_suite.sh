#!/usr/bin/env bash
# Generates the full embedded suite (train, validation, test) at the split
# sizes of configs/suite.py, then evaluates the reference policies on the
# validation split. Usage: launch/generate_suite.sh [OUT_DIR] [WORKERS]
# NUM_SCENARIOS=N overrides every split's size (a smoke run).
#
# At ~9 scenarios/s on 2 cores the 20,000-scenario train split takes about
# 40 minutes and ~26 GB; run it once per suite version.
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-data_cache/suite}
workers=${2:-2}
py=${PYTHON:-.venv/bin/python}

sizes=$("$py" -c 'from cplanner_jax.scenarios import generate
c = generate.load_config()
print(" ".join(f"{k}={v}" for k, v in c.split_sizes.items()))')
seed=0
for pair in $sizes; do
  split=${pair%%=*}; num=${NUM_SCENARIOS:-${pair#*=}}
  # Splits draw disjoint seed streams from the same --seed.
  "$py" -m cplanner_jax.scenarios.generate --split "$split" --num-scenarios "$num" \
      --seed "$seed" --out "$out/$split" --workers "$workers"
done

for policy in expert constant_velocity; do
  "$py" -m cplanner_jax.evaluate --config configs/evaluate.py \
      --config.data.path="$out/validation/validation.tfrecord*" \
      --config.policy.name="$policy" --config.sim.agents=idm \
      --config.output_dir="$out/eval/$policy"
done
