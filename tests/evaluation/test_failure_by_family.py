"""`benchmarks/failure_by_family.py` counts an evaluation's episodes per
generated family (loaded from its path: benchmarks/ is not a package)."""

import json

import numpy as np
import pytest

from cplanner_jax.data import datatypes, writer
from cplanner_jax.scenarios import generate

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


def test_at_rest_starts_count_apart(tool, tmp_path):
  row = lambda i, col: {'scenario_id': f'gen-va-0-{i}-cr', 'off_road': False,
                        'collision': col, 'progress': 1.0}
  path = _write(tmp_path, [row(0, True), row(1, False), row(2, True)])
  table = tool.by_family(path, {'gen-va-0-0-cr': True, 'gen-va-0-1-cr': False,
                                'gen-va-0-2-cr': True})
  assert table['cruise, at rest']['collision'] == 2
  assert table['cruise, at rest']['episodes'] == 2
  assert table['cruise'] == {'episodes': 1, 'off_road': 0, 'collision': 0,
                             'PR': 100.0}
  with pytest.raises(SystemExit, match='is not in --data'):
    tool.by_family(path, {'gen-va-0-0-cr': True})


def test_starts_at_rest_reads_the_logged_speed(tool, tmp_path):
  """Two generated scenes, one SDC set at rest at the current frame: the
  records say which."""
  config = generate.load_config()
  scenes = [generate.generate_one('cruise', 'validation', 0, i, config)[0]
            for i in range(2)]
  t = datatypes.CURRENT_TIME_INDEX
  log = scenes[1].log_trajectory
  sdc = int(scenes[1].sdc_index)
  vel_x, vel_y = np.array(log.vel_x), np.array(log.vel_y)
  vel_x[sdc, t] = vel_y[sdc, t] = 0.0
  scenes[1] = scenes[1].replace(log_trajectory=log.replace(vel_x=vel_x,
                                                           vel_y=vel_y))
  path = tmp_path / 'two.tfrecord'
  writer.write_scenarios(str(path), scenes)
  at_rest = tool.starts_at_rest(str(path))
  ids = [bytes(np.asarray(s.scenario_id)).rstrip(b'\0').decode()
         for s in scenes]
  assert at_rest[ids[1]] is True
  first = scenes[0].log_trajectory
  sdc = int(scenes[0].sdc_index)
  speed = np.hypot(np.asarray(first.vel_x)[sdc, t],
                   np.asarray(first.vel_y)[sdc, t])
  assert at_rest[ids[0]] is bool(speed < tool.AT_REST_SPEED)


def test_start_from_rest_summary():
  tool = load_benchmark('start_from_rest')
  row = tool.summary({'planner': np.array([0.0, 0.05, 0.3, 0.7]),
                      'log': np.array([0.0, 0.0, 0.0, 0.02])})
  assert row['scenarios'] == 4
  assert row['share_moving'] == 0.5
  np.testing.assert_allclose([row['median_dx'], row['mean_dx'],
                              row['log_mean_dx']], [0.175, 0.2625, 0.005])


def test_label_fit_summary_buckets_by_the_logs_step():
  tool = load_benchmark('label_fit')
  values = {'log': np.array([0.0, 0.005, 0.3, 0.7, 1.5, 2.0]),
            'label': np.array([-0.05, -0.03, 0.3, 0.7, 1.5, 2.0]),
            'planner': np.array([0.05, 0.07, 0.35, 0.6, 1.2, 1.8]),
            'speed': np.array([1.0, 0.5, 3.0, 7.0, 15.0, 20.0]),
            'valid': np.array([True, True, True, True, True, False])}
  rows = tool.summary(values)
  at_rest, moving, fast = (rows['at rest (< 0.01)'], rows['0.01-0.5'],
                           rows['>= 1'])
  assert at_rest['samples'] == 2 and fast['samples'] == 1
  np.testing.assert_allclose([at_rest['error'], at_rest['abs_error'],
                              at_rest['ego_speed']], [0.1, 0.1, 0.75])
  np.testing.assert_allclose(moving['error'], 0.05)
  np.testing.assert_allclose(fast['error'], -0.3)
