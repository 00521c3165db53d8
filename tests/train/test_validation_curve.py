"""The convergence rule of `benchmarks/validation_curve.py`."""

import json

from tests.benchmark_helpers import load_benchmark

curve_lib = load_benchmark('validation_curve')


def _workdir(tmp_path, rows, num_scenarios=200):
  (tmp_path / 'config.json').write_text(json.dumps(
      {'validation': {'num_scenarios': num_scenarios}}))
  with open(tmp_path / 'metrics.jsonl', 'w') as f:
    for step, (OR, CR, PR, mAR) in rows:
      f.write(json.dumps({'step': step, 'kind': 'validation', 'OR': OR,
                          'CR': CR, 'PR': PR, 'mAR': mAR,
                          'failure': OR + CR}) + '\n')
      f.write(json.dumps({'step': step, 'kind': 'train', 'loss': 1.0}) + '\n')
  return tmp_path


def test_a_rate_that_stays_at_zero_is_flat(tmp_path):
  # OR 0 -> 0 has a binomial standard error of 0; it has not moved.
  workdir = _workdir(tmp_path, [(900, (0.0, 4.5, 96.3, 85.3)),
                                (1200, (0.0, 4.5, 96.5, 86.0))])
  result = curve_lib.curve(workdir)
  assert result['points'][1]['change_se']['OR'] == 0.0
  assert result['flattened'] is True


def test_a_change_beyond_its_standard_error_is_not_flat(tmp_path):
  workdir = _workdir(tmp_path, [(900, (5.0, 4.5, 96.1, 81.0)),
                                (1200, (1.0, 6.0, 95.8, 82.5))])
  result = curve_lib.curve(workdir)
  change, se = (result['points'][1]['change']['OR'],
                result['points'][1]['change_se']['OR'])
  assert abs(change) > se > 0
  assert result['flattened'] is False
  assert result['best_step']['OR'] == 1200
  assert result['best_step']['mAR'] == 1200


def test_rule_per_rate():
  assert curve_lib.is_flat(0.0, 0.0)
  assert curve_lib.is_flat(-1.0, 2.0)
  assert not curve_lib.is_flat(0.5, 0.0)
  assert not curve_lib.is_flat(-3.0, 2.5)
