"""The training-curve plot reads a workdir's metrics.jsonl: the loss and
one line per closed-loop rate, a PNG of a fixed size, a missing file named."""

import json

import matplotlib.pyplot as plt
import numpy as np
import pytest

from cplanner_jax.visualize import training_curve
from tests.visualize import visualize_helpers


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


def _write_metrics(workdir, num_train: int = 5, num_validation: int = 2):
  rows = [{'step': s, 'kind': 'train', 'loss': 1.0 / s}
          for s in range(1, num_train + 1)]
  rows += [{'step': s, 'kind': 'validation', 'CR': 10.0 * s, 'OR': 1.0 * s,
            'PR': 50.0 + s} for s in range(2, 2 * num_validation + 1, 2)]
  (workdir / 'metrics.jsonl').write_text(
      '\n'.join(json.dumps(r) for r in rows))


def test_one_loss_line_and_one_line_per_closed_loop_rate(tmp_path):
  _write_metrics(tmp_path, num_train=5, num_validation=2)
  fig = training_curve.figure(tmp_path, title='tiny')
  ax_loss, ax_val = fig.axes
  (loss,) = ax_loss.lines
  np.testing.assert_allclose(loss.get_xdata(), [1, 2, 3, 4, 5])
  np.testing.assert_allclose(loss.get_ydata(), [1, 1 / 2, 1 / 3, 1 / 4, 1 / 5])
  assert [line.get_label() for line in ax_val.lines] == ['CR', 'OR', 'PR']
  np.testing.assert_allclose(ax_val.lines[0].get_ydata(), [20.0, 40.0])
  assert all(list(line.get_xdata()) == [2, 4] for line in ax_val.lines)
  assert fig.texts[0].get_text() == 'tiny'
  plt.close(fig)


def test_the_png_is_ten_by_3_6_inches_at_110_dpi(tmp_path):
  _write_metrics(tmp_path)
  out = tmp_path / 'plots' / 'curve.png'
  training_curve.plot(tmp_path, out)
  assert visualize_helpers.png_size(out) == (1100, 396)


def test_the_command_names_the_missing_metrics_file(tmp_path):
  with pytest.raises(SystemExit,
                     match=rf'training_curve: {tmp_path}/metrics.jsonl: no '
                           r'metrics \(not a training workdir\?\)'):
    training_curve.main([str(tmp_path), '--out', str(tmp_path / 'c.png')])
  assert not (tmp_path / 'c.png').exists()
