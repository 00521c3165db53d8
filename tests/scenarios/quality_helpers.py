"""Scoring a generated shard in a worker process (see `test_quality.py`)."""

from cplanner_jax.data import reader
from cplanner_jax.scenarios import validate


def score_shard(path: str) -> list:
  return [validate.score(s) for s in reader.read_scenarios(path)]
