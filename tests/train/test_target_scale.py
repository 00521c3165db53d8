"""The target-scale benchmark's statistics and its sample kinds.

`benchmarks/target_scale.py` is loaded from its path; no checkpoint.
"""

import dataclasses

import numpy as np
import pytest

from cplanner_jax.train import samples as samples_lib
from tests.benchmark_helpers import load_benchmark


@pytest.fixture(scope='module')
def target_scale():
  return load_benchmark('target_scale')


def test_scale_summary_hand_values(target_scale):
  # dx at sigma_data, dy 10x it with one outlier, dyaw constant.
  values = np.zeros((100, 3))
  values[:, 0] = np.where(np.arange(100) % 2, 0.5, -0.5)
  values[:, 1] = np.where(np.arange(100) % 2, 5.0, -5.0)
  values[0, 1] = 50.0
  summary = target_scale.scale_summary(values, 0.5)
  assert summary['dx']['std_over_sigma_data'] == pytest.approx(1.0)
  assert summary['dx']['max_over_sigma_data'] == pytest.approx(1.0)
  assert summary['dy']['max_over_sigma_data'] == pytest.approx(100.0)
  assert summary['dy']['std_over_sigma_data'] == pytest.approx(
      values[:, 1].std() / 0.5)
  assert summary['dy']['p99_over_sigma_data'] == pytest.approx(
      np.percentile(np.abs(values[:, 1]), 99) / 0.5)
  assert summary['dyaw'] == {'std_over_sigma_data': 0.0,
                             'p99_over_sigma_data': 0.0,
                             'max_over_sigma_data': 0.0}


def test_scale_summary_refuses_no_targets(target_scale):
  with pytest.raises(ValueError, match='no valid target'):
    target_scale.scale_summary(np.zeros((0, 3)), 0.5)


def test_sample_kinds_switch_one_source_each(target_scale):
  base = samples_lib.SampleConfig(
      perturbation=samples_lib.PerturbationConfig(probability=0.5),
      aggregation=samples_lib.AggregationConfig(frames=1, rollout_steps=3))
  kinds = target_scale.sample_configs(base, 4)
  assert set(kinds) == {'log', 'perturbed', 'aggregated'}
  assert all(k.frames_per_scenario == 4 for k in kinds.values())
  assert kinds['log'].perturbation.probability == 0
  assert kinds['log'].aggregation.frames == 0
  assert kinds['perturbed'].perturbation == dataclasses.replace(
      base.perturbation, probability=1.0)
  assert kinds['perturbed'].aggregation.frames == 0
  assert kinds['aggregated'].perturbation.probability == 0
  assert kinds['aggregated'].aggregation.frames == 4
  assert kinds['aggregated'].aggregation.rollout_steps == 3
