"""The committed demo checkpoint loads as the evaluator's consistency
planner (`checkpoints/demo/`, trained by configs/demo.py)."""

import pathlib

import jax
import numpy as np

from cplanner_jax.planning import checkpoint

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_the_demo_checkpoint_is_a_trained_consistency_planner():
  planner, params, config = checkpoint.load_planner(
      ROOT / 'checkpoints' / 'demo', 'config.policy.checkpoint')
  assert planner.kind == 'consistency'
  assert config.planner.size == 'small'
  leaves = jax.tree.leaves(params)
  assert leaves and all(np.all(np.isfinite(leaf)) for leaf in leaves)
  # Trained: the output layer, zero at initialisation (a fresh decoder
  # outputs exactly c_skip a), has moved away from zero.
  out = params['decoder']['final_layer']['ffn_out']['kernel']
  assert np.abs(np.asarray(out)).max() > 1e-3


def test_the_demo_baseline_checkpoint_is_an_mlp_decoder():
  planner, params, config = checkpoint.load_planner(
      ROOT / 'checkpoints' / 'demo_mlp', 'config.policy.checkpoint')
  assert planner.kind == 'mlp'
  # The same data, steps and schedule as the consistency demo.
  _, _, demo_config = checkpoint.load_planner(ROOT / 'checkpoints' / 'demo')
  for field in ('num_train_steps', 'batch_size', 'seed'):
    assert config[field] == demo_config[field], field
  assert config.optimizer.to_dict() == demo_config.optimizer.to_dict()
  assert config.data.frames_per_scenario == (
      demo_config.data.frames_per_scenario)
  leaves = jax.tree.leaves(params)
  assert leaves and all(np.all(np.isfinite(leaf)) for leaf in leaves)
