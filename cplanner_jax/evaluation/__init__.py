"""The closed-loop evaluator: one component, called by every user.

    python -m cplanner_jax.evaluate --config configs/evaluate.py
    python -m cplanner_jax.evaluate --config configs/reproduce.py

Modules, each importing only those before it (none imports the command
line, `cplanner_jax.evaluate`, which imports them):
  * `rollout`: the jitted batch rollout and its per-scenario rows;
  * `summary`: OR, CR, PR, mAR from rows, and the printed table;
  * `outputs`: the resumable output files and the multi-process gather;
  * `policies`: the ego policies by registry name (`methods.py`);
  * `evaluator`: `Evaluator` (the sequence every caller runs) and
    `evaluate(config)` (a config's run over its scenario stream);
  * `reproduce`: the reproduction table, `evaluate` per method and seed.
"""

from cplanner_jax.evaluation.evaluator import Evaluator
from cplanner_jax.evaluation.evaluator import NoScenariosError
from cplanner_jax.evaluation.evaluator import evaluate
from cplanner_jax.evaluation.policies import CheckpointError
from cplanner_jax.evaluation.policies import LoadedPolicy
from cplanner_jax.evaluation.policies import load_learned_policy
from cplanner_jax.evaluation.policies import load_policy
from cplanner_jax.evaluation.policies import reference_policy
from cplanner_jax.evaluation.rollout import STEP_METRICS
from cplanner_jax.evaluation.rollout import TRAJECTORY_FIELDS
from cplanner_jax.evaluation.rollout import batch_rows
from cplanner_jax.evaluation.rollout import index_keys
from cplanner_jax.evaluation.rollout import make_batch_rollout
from cplanner_jax.evaluation.rollout import scenario_keys
from cplanner_jax.evaluation.summary import format_table
from cplanner_jax.evaluation.summary import summarize

__all__ = ['CheckpointError', 'Evaluator', 'LoadedPolicy', 'NoScenariosError',
           'STEP_METRICS', 'TRAJECTORY_FIELDS', 'batch_rows', 'evaluate',
           'format_table', 'index_keys', 'load_learned_policy',
           'load_policy', 'make_batch_rollout', 'reference_policy',
           'scenario_keys', 'summarize']
