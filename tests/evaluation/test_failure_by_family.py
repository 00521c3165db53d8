"""`benchmarks/failure_by_family.py` counts an evaluation's episodes per
generated family (loaded from its path: benchmarks/ is not a package)."""

import json

import pytest

from tests.benchmark_helpers import load_benchmark


@pytest.fixture(scope='module')
def tool():
  return load_benchmark('failure_by_family')


def _write(tmp_path, rows):
  path = tmp_path / 'per_scenario.jsonl'
  path.write_text(''.join(json.dumps(r) + '\n' for r in rows))
  return path


def test_counts_per_family(tool, tmp_path):
  row = lambda i, code, off, col, p: {
      'scenario_id': f'gen-va-0-{i}-{code}', 'off_road': off,
      'collision': col, 'progress': p}
  path = _write(tmp_path, [row(0, 'fm', True, False, 1.0),
                           row(1, 'fm', True, True, 0.5),
                           row(2, 'rt', False, False, 0.25)])
  table = tool.by_family(path)
  assert table == {
      'freeway_merge': {'episodes': 2, 'off_road': 2, 'collision': 1,
                        'PR': 75.0},
      'right_turn': {'episodes': 1, 'off_road': 0, 'collision': 0,
                     'PR': 25.0}}


def test_an_id_of_no_family_names_the_file_and_line(tool, tmp_path):
  path = _write(tmp_path, [{'scenario_id': 'womd-1234', 'off_road': False,
                            'collision': False, 'progress': 1.0}])
  with pytest.raises(SystemExit, match=r'per_scenario.jsonl:1: scenario_id'):
    tool.by_family(path)
