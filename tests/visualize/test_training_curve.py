"""The training-curve plot reads a workdir's metrics.jsonl."""

import json

import pytest

from cplanner_jax.visualize import training_curve


def test_curve_keeps_the_last_row_of_a_repeated_step(tmp_path):
  rows = [{'step': 1, 'kind': 'train', 'loss': 1.0},
          {'step': 2, 'kind': 'train', 'loss': 0.9},
          {'step': 2, 'kind': 'validation', 'CR': 50.0, 'OR': 10.0,
           'PR': 60.0},
          # a resumed run logs step 2 again
          {'step': 2, 'kind': 'train', 'loss': 0.8},
          {'step': 3, 'kind': 'train', 'loss': 0.5}]
  (tmp_path / 'metrics.jsonl').write_text(
      '\n'.join(json.dumps(r) for r in rows))
  train, validation = training_curve.read_metrics(tmp_path)
  assert [r['loss'] for r in train] == [1.0, 0.8, 0.5]
  assert [r['CR'] for r in validation] == [50.0]
  out = tmp_path / 'curve.png'
  training_curve.plot(tmp_path, out)
  assert out.read_bytes()[:4] == b'\x89PNG'


def test_a_directory_without_metrics_is_a_clear_error(tmp_path):
  with pytest.raises(FileNotFoundError, match='metrics.jsonl'):
    training_curve.read_metrics(tmp_path)
