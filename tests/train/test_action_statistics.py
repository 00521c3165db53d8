"""The action standardisation's statistics come from the training split:
one pass over the TFDS dataset, cached beside it, written into the run's
config."""

import pathlib

import jax
import numpy as np
import pytest

from cplanner_jax import tokenize
from cplanner_jax.data import datatypes
from cplanner_jax.data import reader
from cplanner_jax.models import actions
from cplanner_jax.train import action_statistics
from cplanner_jax.train import trainer


def _steps_from_the_records(config):
  """The same statistics by another path: the records read one scenario
  and one frame at a time."""
  padding = datatypes.PaddingConfig(
      max_num_objects=config.data.max_num_objects,
      max_num_roadgraph_points=config.data.max_num_roadgraph_points)
  target = jax.jit(actions.expert_action_targets, static_argnums=3)
  lo, hi = config.data.frame_range
  steps = []
  for scenario in reader.read_scenarios(config.data.train_path,
                                        padding=padding, skip_bad=True):
    sdc = int(np.argmax(scenario.object_metadata.is_sdc))
    for t in range(lo, hi + 1):
      step, mask = target(scenario.log_trajectory, sdc, t, 1)
      if bool(mask[0]):
        steps.append(np.asarray(actions.normalize(step[0], clip=True)))
  return np.stack(steps)


def test_the_statistics_are_the_training_splits(train_config):
  builder = trainer.prepare_dataset(
      train_config.data,
      tokenize.TokenizerConfig.from_config(train_config.tokenizer),
      datatypes.PaddingConfig.from_section(train_config.data))
  assert train_config.planner.action.standardize
  assert train_config.planner.action.mean is None
  fitted = action_statistics.fit_config(train_config, builder)
  steps = _steps_from_the_records(train_config)
  mean, std, count = action_statistics.moments(steps)
  np.testing.assert_allclose(fitted.planner.action.mean, mean, rtol=1e-5,
                             atol=1e-7)
  np.testing.assert_allclose(fitted.planner.action.std, std, rtol=1e-5)
  # The caller's config is not changed; the fitted one builds the space.
  assert train_config.planner.action.mean is None
  space = actions.ActionSpace.from_config(fitted.planner.action)
  assert space.standardized
  encoded = np.asarray(actions.standardize(steps, space), np.float64)
  np.testing.assert_allclose(encoded.mean(0), 0.0, atol=1e-4)
  np.testing.assert_allclose(encoded.std(0), actions.SIGMA_DATA, rtol=1e-4)
  # Cached in the dataset's directory, keyed by what they depend on.
  cached = list(pathlib.Path(builder.data_dir).glob('action_statistics-*.json'))
  assert len(cached) == 1
  stats = action_statistics.dataset_statistics(
      builder, 'train', tuple(train_config.data.frame_range), space)
  assert stats['num_steps'] == count
  train_config.data.frame_range = (20, 60)
  other = action_statistics.fit_config(train_config, builder)
  assert len(list(pathlib.Path(builder.data_dir).glob('action_statistics-*.json'))) == 2
  assert other.planner.action.mean != fitted.planner.action.mean
  # Off, or given: nothing is fitted.
  train_config.planner.action.standardize = False
  assert action_statistics.fit_config(
      train_config, builder).planner.action.mean is None


def test_a_run_does_not_resume_under_another_action_encoding(train_config,
                                                             tmp_path):
  from cplanner_jax.planning import checkpoint
  fitted = train_config.copy_and_resolve_references()
  fitted.planner.action.mean = (0.1, 0.0, 0.0)
  fitted.planner.action.std = (0.2, 0.01, 0.1)
  checkpoint.save_config(tmp_path, fitted)
  ours = actions.ActionSpace.from_config(train_config.planner.action)
  theirs = actions.ActionSpace.from_config(fitted.planner.action)
  trainer.check_resumed_encoding(tmp_path, ours)  # no checkpoint
  (tmp_path / checkpoint.CHECKPOINTS / '1').mkdir(parents=True)
  trainer.check_resumed_encoding(tmp_path, theirs)  # the same encoding
  with pytest.raises(ValueError, match='config.planner.action'):
    trainer.check_resumed_encoding(tmp_path, ours)
