"""The batch evaluator on small generated records and the real scenario."""

import json
import os
import pathlib

import numpy as np
import pytest

import distributed_helpers
import evaluation_helpers

from cplanner_jax import config_files
from cplanner_jax import evaluation
from cplanner_jax.data import datatypes, testing, tfrecord, writer
from cplanner_jax.sim import waymax_adapter
from cplanner_jax.sim.metrics import episode

_PADDING = testing.SMALL_PADDING  # 8 objects, 500 roadgraph points


def _config(tmp_path, data_path, **overrides):
  config = config_files.load('evaluate')
  config.data.path = str(data_path)
  config.data.max_num_objects = _PADDING.max_num_objects
  config.data.max_num_roadgraph_points = _PADDING.max_num_roadgraph_points
  config.batch_size = 2
  config.output_dir = str(tmp_path / 'out')
  config.progress_bar = False
  for key, value in overrides.items():
    node = config
    *parents, leaf = key.split('.')
    for p in parents:
      node = node[p]
    node[leaf] = value
  return config


@pytest.fixture(scope='module')
def records(tmp_path_factory):
  """3 good records around one that fails to parse."""
  scenarios = [testing.random_scenario(seed, _PADDING) for seed in range(3)]
  encoded = [writer.encode_scenario(s) for s in scenarios]
  path = tmp_path_factory.mktemp('data') / 'mixed.tfrecord'
  tfrecord.write_records(path, [encoded[0], b'\x0a\x03not a proto',
                                encoded[1], encoded[2]])
  return path, scenarios


@pytest.fixture(scope='module')
def evaluated(records, tmp_path_factory):
  path, _ = records
  tmp = tmp_path_factory.mktemp('eval')
  config = _config(tmp, path, save_trajectories=True, **{
      'sim.agents': 'log', 'policy.name': 'expert'})
  summary = evaluation.evaluate(config)
  return summary, tmp / 'out'


def test_outputs_and_skipped_record(evaluated, records):
  summary, out = evaluated
  _, scenarios = records
  rows = [json.loads(line)
          for line in (out / 'per_scenario.jsonl').read_text().splitlines()]
  assert [r['scenario_id'] for r in rows] == [
      datatypes.decode_scenario_id(s.scenario_id) for s in scenarios]
  assert summary['num_scenarios'] == 3 and summary['num_failed'] == 1
  assert len(summary['failed']) == 1
  # 3 scenarios in batches of 2: the padded last batch reuses the compile.
  assert summary['num_compiles'] == 1
  keys = {'scenario_id', 'policy', 'agents', 'off_road', 'collision',
          'progress', 'ar_0.75', 'ar_0.8', 'ar_0.85', 'ar_0.9', 'ar_0.95',
          'mAR', 'intention', 'steps'}
  for row in rows:
    assert keys <= set(row)
    assert row['policy'] == 'expert' and row['agents'] == 'log'
    assert row['intention'] in episode.INTENTIONS
    steps = row['steps']
    assert steps['frames'] == list(range(10, 91))
    for name in evaluation.STEP_METRICS:
      assert len(steps[name]) == 81
    # The expert replays the log exactly (DeltaLocal), so no divergence.
    div = [d for d in steps['log_divergence'] if d is not None]
    assert div and max(div) < 1e-3
    assert 0.0 <= row['progress'] <= 1.0
  on_disk = json.loads((out / 'summary.json').read_text())
  assert on_disk['all']['count'] == 3
  mean_or = 100 * np.mean([r['off_road'] for r in rows])
  assert on_disk['all']['OR'] == pytest.approx(mean_or)
  mean_mar = 100 * np.mean([r['mAR'] for r in rows])
  assert on_disk['all']['mAR'] == pytest.approx(mean_mar)
  present = [c for c, a in on_disk['per_intention'].items() if a['count']]
  assert on_disk['intention_mean']['num_classes'] == len(present)


def test_trajectories_saved(evaluated, records):
  _, out = evaluated
  _, scenarios = records
  for s in scenarios:
    data = np.load(out / 'trajectories' /
                   f'{datatypes.decode_scenario_id(s.scenario_id)}.npz')
    assert set(data.files) == set(evaluation.TRAJECTORY_FIELDS)
    assert data['x'].shape == (_PADDING.max_num_objects, 91)
    # Log playback: non-SDC objects follow their log exactly.
    valid = data['valid'] & s.log_trajectory.valid
    np.testing.assert_allclose(data['x'][valid], s.log_trajectory.x[valid],
                               atol=1e-3)


def test_an_evaluation_converts_sim_and_padding_once(records, tmp_path,
                                                     monkeypatch):
  # `evaluate` converts `config.sim` before the evaluator exists (the
  # policy needs its dynamics); the evaluator takes that SimConfig.
  from cplanner_jax.evaluation import evaluator as evaluator_lib  # pylint: disable=g-import-not-at-top
  calls = []
  sim_config_from = evaluator_lib.sim_config_from
  from_section = datatypes.PaddingConfig.from_section.__func__

  def counted_sim(section):
    calls.append('sim')
    return sim_config_from(section)

  def counted_padding(cls, section):
    calls.append('padding')
    return from_section(cls, section)

  monkeypatch.setattr(evaluator_lib, 'sim_config_from', counted_sim)
  monkeypatch.setattr(datatypes.PaddingConfig, 'from_section',
                      classmethod(counted_padding))
  path, _ = records
  evaluation.evaluate(_config(tmp_path, path, **{
      'sim.agents': 'log', 'policy.name': 'expert'}))
  assert sorted(calls) == ['padding', 'sim']


def test_table_shape():
  agg = {'count': 3, 'OR': 1.0, 'CR': 2.0, 'PR': 93.5, 'mAR': 50.0}
  # pylint: disable-next=protected-access
  table = evaluation.format_table([('expert (idm) all', agg)])
  header, rule, row = table.splitlines()
  assert [c.strip() for c in header.split('|')[1:-1]] == [
      'method', 'episodes', 'OR', 'CR', 'PR', 'mAR']
  assert '93.50' in row and '50.00' in row and set(rule) <= set('|-')


def test_bad_config_names_the_field(tmp_path, records):
  path, _ = records
  with pytest.raises(ValueError, match='policy.name'):
    evaluation.evaluate(_config(tmp_path, path, **{'policy.name': 'nope'}))
  with pytest.raises(ValueError, match='agents'):
    evaluation.evaluate(_config(tmp_path, path, **{'sim.agents': 'nope'}))
  with pytest.raises(ValueError, match='chunk_size'):
    evaluation.evaluate(_config(tmp_path, path, chunk_size=0))
  with pytest.raises(ValueError, match='backend'):
    evaluation.evaluate(_config(tmp_path, path, **{'sim.backend': 'nope'}))


def test_waymax_backend_without_waymax_fails_before_reading(tmp_path):
  if waymax_adapter.available():
    pytest.skip('Waymax is installed')
  config = _config(tmp_path, tmp_path / 'missing.tfrecord',
                   **{'sim.backend': 'waymax', 'sim.environment': 'waymax'})
  with pytest.raises(waymax_adapter.WaymaxUnavailableError,
                     match="backend='waymax'"):
    evaluation.evaluate(config)


def test_waymax_backend_refuses_the_harness_before_reading(tmp_path):
  # The protocol's harness environment with IDM agents is not what Waymax
  # computes: refused with or without Waymax, before any data is read.
  config = _config(tmp_path, tmp_path / 'missing.tfrecord',
                   **{'sim.backend': 'waymax'})
  with pytest.raises(waymax_adapter.UnsupportedOnWaymaxError,
                     match="config.sim.environment='harness'"):
    evaluation.evaluate(config)


@pytest.mark.womd
@pytest.mark.slow
def test_real_scenario_expert_delta_local(womd_example_path, tmp_path):
  config = config_files.load('evaluate')
  config.data.path = str(womd_example_path)
  config.batch_size = 1
  config.output_dir = str(tmp_path / 'out')
  config.progress_bar = False
  config.sim.agents = 'log'
  config.sim.dynamics = 'delta_local'
  summary = evaluation.evaluate(config)
  assert summary['num_scenarios'] == 1 and summary['num_failed'] == 0
  row = json.loads((tmp_path / 'out' / 'per_scenario.jsonl').read_text())
  assert row['scenario_id'] == 'a3bb37c25ce56418'
  divergence = [d for d in row['steps']['log_divergence'] if d is not None]
  assert len(divergence) == 81 and max(divergence) < 1e-3
  assert not row['collision'] and not any(row['steps']['overlap'])
  assert row['progress'] == 1.0  # the log's own end


def test_grid_offroad_matches_the_exact_default_on_small_maps(
    evaluated, records, tmp_path):
  path, _ = records
  summary, out = evaluated  # exact_offroad=True, the default
  config = _config(tmp_path, path, **{'sim.agents': 'log',
                                      'metrics.exact_offroad': False})
  grid = evaluation.evaluate(config)
  read = lambda d: [json.loads(line)['steps']['offroad'] for line in
                    (d / 'per_scenario.jsonl').read_text().splitlines()]
  assert read(tmp_path / 'out') == read(out)
  assert grid['all']['OR'] == summary['all']['OR']


def test_a_scenarios_randomness_does_not_depend_on_batch_or_chunk(
    records, tmp_path):
  path, _ = records
  read = lambda d: [(r['scenario_id'], r['steps']['log_divergence'])
                    for r in map(json.loads, (d / 'per_scenario.jsonl')
                                 .read_text().splitlines())]
  results = []
  for batch_size, chunk_size in ((1, 1), (2, 2), (3, 2)):
    out = tmp_path / f'b{batch_size}c{chunk_size}'
    config = _config(tmp_path, path, batch_size=batch_size,
                     chunk_size=chunk_size, output_dir=str(out),
                     **{'sim.agents': 'log', 'sim.num_steps': 20,
                        'policy.label': 'noisy'})
    evaluation.evaluate(config, policy=evaluation_helpers.noisy_constant_velocity)
    results.append(read(out))
  assert results[0] == results[1] == results[2]
  # The noise is there, and differs between scenarios and seeds.
  first = [d for d in results[0][0][1] if d is not None]
  assert max(first) > 0.05
  assert results[0][0][1] != results[0][1][1]
  config = _config(tmp_path, path, seed=1, output_dir=str(tmp_path / 's1'),
                   **{'sim.agents': 'log', 'sim.num_steps': 20})
  evaluation.evaluate(config, policy=evaluation_helpers.noisy_constant_velocity)
  assert read(tmp_path / 's1') != results[0]


def test_scenario_keys_are_fold_in_of_the_stream_index():
  import jax  # pylint: disable=g-import-not-at-top
  seed = jax.random.PRNGKey(3)
  keys = evaluation.scenario_keys(seed, 5, 3)
  for i, key in enumerate(keys):
    np.testing.assert_array_equal(key, jax.random.fold_in(seed, 5 + i))


def test_nothing_read_says_so_keeps_earlier_outputs_and_exits_nonzero(
    tmp_path):
  import subprocess  # pylint: disable=g-import-not-at-top
  import sys  # pylint: disable=g-import-not-at-top
  empty = tmp_path / 'empty.tfrecord'
  empty.write_bytes(b'')
  out = tmp_path / 'out'
  out.mkdir()
  (out / 'per_scenario.jsonl').write_text('{"from": "an earlier run"}\n')
  with pytest.raises(evaluation.NoScenariosError, match='empty.tfrecord'):
    evaluation.evaluate(_config(tmp_path, empty))
  assert 'earlier run' in (out / 'per_scenario.jsonl').read_text()
  assert not (out / 'summary.json').exists()
  done = subprocess.run(
      [sys.executable, '-m', 'cplanner_jax.evaluate', '--config',
       str(pathlib.Path(__file__).parents[2] / 'configs' / 'evaluate.py'),
       f'--config.data.path={empty}', f'--config.output_dir={out}',
       '--config.progress_bar=False'],
      capture_output=True, text=True, check=False, timeout=300)
  assert done.returncode != 0
  output = done.stdout + done.stderr
  assert 'no scenario was read' in output and str(empty) in output
  # Only what a user needs: no backend-probe chatter, no traceback.
  assert "backend 'tpu'" not in output and 'Traceback' not in output


_SHARDED_SCRIPT = """
import json, sys
import jax
import ml_collections
sys.path.insert(0, {tests!r})
import evaluation_helpers
from cplanner_jax import evaluation

assert jax.device_count() == 4, jax.devices()
config = ml_collections.ConfigDict(json.loads(sys.argv[1]))
summary = evaluation.evaluate(config,
                            policy=evaluation_helpers.noisy_constant_velocity)
print('SHARDED_EVAL_OK', summary['num_devices'], summary['batch_size'])
"""


def _rows(out_dir):
  return (out_dir / 'per_scenario.jsonl').read_text().splitlines()


@pytest.mark.slow
def test_sharded_and_unsharded_evaluation_give_identical_rows(records,
                                                               tmp_path):
  import os  # pylint: disable=g-import-not-at-top
  import subprocess  # pylint: disable=g-import-not-at-top
  import sys  # pylint: disable=g-import-not-at-top
  path, _ = records
  tests = pathlib.Path(__file__).resolve().parent
  # 3 scenarios, batch 3: 4 devices pad it to 4, one scenario each.
  config = _config(tmp_path, path, batch_size=3, chunk_size=2,
                   output_dir=str(tmp_path / 'four'),
                   **{'sim.agents': 'idm', 'sim.num_steps': 10,
                      'policy.label': 'noisy'})
  environ = dict(os.environ)
  environ['XLA_FLAGS'] = (environ.get('XLA_FLAGS', '') +
                          ' --xla_force_host_platform_device_count=4')
  environ['JAX_PLATFORMS'] = 'cpu'
  result = subprocess.run(
      [sys.executable, '-c', _SHARDED_SCRIPT.format(tests=str(tests)),
       config.to_json()],
      cwd=tests.parents[1], env=environ, capture_output=True, text=True,
      timeout=300, check=False)
  assert result.returncode == 0, result.stderr[-4000:]
  assert 'SHARDED_EVAL_OK 4 4' in result.stdout
  config.output_dir = str(tmp_path / 'one')
  summary = evaluation.evaluate(config,
                              policy=evaluation_helpers.noisy_constant_velocity)
  assert summary['num_devices'] == 1
  assert _rows(tmp_path / 'four') == _rows(tmp_path / 'one')
  assert len(_rows(tmp_path / 'one')) == 3


def test_a_killed_evaluation_resumes_from_the_rows_written(records,
                                                           tmp_path):
  # Its own copy: the end rewrites it.
  path = tmp_path / 'mine.tfrecord'
  path.write_bytes(records[0].read_bytes())
  config = _config(tmp_path, path, batch_size=1, chunk_size=1,
                   **{'sim.agents': 'log', 'sim.num_steps': 10,
                      'policy.label': 'noisy'})
  evaluation.evaluate(config, policy=evaluation_helpers.noisy_constant_velocity)
  out = tmp_path / 'out'
  whole = _rows(out)
  assert len(whole) == 3
  # A kill after the first batch, in the middle of writing the second row.
  (out / 'per_scenario.jsonl').write_text(whole[0] + '\n' + whole[1][:40])
  (out / 'summary.json').unlink()
  summary = evaluation.evaluate(
      config, policy=evaluation_helpers.noisy_constant_velocity)
  assert summary['num_resumed'] == 1 and summary['num_scenarios'] == 3
  assert _rows(out) == whole
  assert json.loads((out / 'summary.json').read_text())['num_scenarios'] == 3
  # Another run's rows are not resumed: a new seed starts over.
  config.seed = 1
  summary = evaluation.evaluate(
      config, policy=evaluation_helpers.noisy_constant_velocity)
  assert summary['num_resumed'] == 0
  assert len(_rows(out)) == 3 and _rows(out) != whole
  # Everything written already: the summary is rebuilt from the rows.
  again = evaluation.evaluate(
      config, policy=evaluation_helpers.noisy_constant_velocity)
  assert again['num_resumed'] == 3 and again['all'] == summary['all']
  # Records rewritten at the same path (a new suite version) are another
  # run's data: it starts over rather than keep the old rows.
  stat = path.stat()
  os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
  fresh = evaluation.evaluate(
      config, policy=evaluation_helpers.noisy_constant_velocity)
  assert fresh['num_resumed'] == 0 and fresh['all'] == summary['all']


_PROCESS_SCRIPT = """
import json, sys
sys.path.insert(0, {tests!r})
from cplanner_jax import cli
cli.initialize_distributed()
import jax
import ml_collections
import evaluation_helpers
from cplanner_jax import evaluation

config = ml_collections.ConfigDict(json.loads(sys.argv[1]))
summary = evaluation.evaluate(config,
                            policy=evaluation_helpers.noisy_constant_velocity)
print('PROCESS_EVAL_OK', jax.process_index(), summary['num_processes'],
      summary['num_scenarios'], summary['num_resumed'])
"""


def _run_processes(config, count):
  import os  # pylint: disable=g-import-not-at-top
  import sys  # pylint: disable=g-import-not-at-top
  tests = pathlib.Path(__file__).resolve().parent
  return distributed_helpers.run_processes(
      [sys.executable, '-c', _PROCESS_SCRIPT.format(tests=str(tests)),
       config.to_json()], count, dict(os.environ, JAX_PLATFORMS='cpu'),
      cwd=tests.parents[1], timeout=300)


@pytest.mark.slow
def test_two_processes_read_their_own_shards_and_process_0_writes_the_rows(
    tmp_path):
  """Three shards over two processes (one reads two, one reads one, a bad
  record among them): the gathered rows are the rows of one process, in
  the same order, with the same random streams; a rerun resumes them."""
  scenarios = [testing.random_scenario(seed, _PADDING) for seed in range(5)]
  encoded = [writer.encode_scenario(s) for s in scenarios]
  data = tmp_path / 'data'
  data.mkdir()
  shards = [[encoded[0], b'\x0a\x03not a proto', encoded[1]], [encoded[2]],
            encoded[3:]]
  for i, records in enumerate(shards):
    tfrecord.write_records(data / f'eval.tfrecord-{i:05d}-of-00003', records)
  spec = data / 'eval.tfrecord@3'
  config = _config(tmp_path, spec, batch_size=2, chunk_size=1,
                   output_dir=str(tmp_path / 'two'),
                   **{'sim.agents': 'idm', 'sim.num_steps': 10,
                      'policy.label': 'noisy'})
  outputs = _run_processes(config, 2)
  for index, output in enumerate(outputs):
    assert f'PROCESS_EVAL_OK {index} 2 5 0' in output, output[-2000:]
  two = tmp_path / 'two'
  assert sorted(p.name for p in two.glob('per_scenario.jsonl.process-*')
                if not p.name.endswith('.json')) == [
                    'per_scenario.jsonl.process-0-of-2',
                    'per_scenario.jsonl.process-1-of-2']
  config.output_dir = str(tmp_path / 'one')
  one_summary = evaluation.evaluate(
      config, policy=evaluation_helpers.noisy_constant_velocity)
  assert _rows(two) == _rows(tmp_path / 'one')
  assert [json.loads(r)['index'] for r in _rows(two)] == [0, 2, 3, 4, 5]
  two_summary = json.loads((two / 'summary.json').read_text())
  for key in ('all', 'intention_mean', 'per_intention', 'num_scenarios',
              'num_failed'):
    assert two_summary[key] == one_summary[key], key
  assert two_summary['num_processes'] == 2
  # The same command again: each process resumes its own rows.
  outputs = _run_processes(_with_output(config, two), 2)
  for index, output in enumerate(outputs):
    assert f'PROCESS_EVAL_OK {index} 2 5 ' in output, output[-2000:]
  # Process 0 has shards 0 and 2 (4 scenarios), process 1 shard 1.
  assert ' 2 5 4' in outputs[0] and ' 2 5 1' in outputs[1]
  assert _rows(two) == _rows(tmp_path / 'one')


def _with_output(config, out_dir):
  config = config.copy_and_resolve_references()
  config.output_dir = str(out_dir)
  return config
