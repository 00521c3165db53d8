"""The reproduction runner's bookkeeping: training runs, their spread, the
verdicts and the committed schema. The evaluator is replaced by a table of
known summaries, so every number checked here is computed by hand."""

import json
import shlex

import numpy as np
import pytest

from cplanner_jax.configs import reproduce as reproduce_config
from cplanner_jax.evaluation import reproduce


def _summary(or_, cr, pr):
  values = {'OR': or_, 'CR': cr, 'PR': pr, 'mAR': 100 - or_ - cr,
            'failure': or_ + cr}
  return {'all': dict(values), 'intention_mean': dict(values),
          'num_scenarios': 10}


# (checkpoint, evaluation seed) -> (OR, CR, PR)
_KNOWN = {
    ('runs/a_seed0', 0): (10.0, 2.0, 90.0), ('runs/a_seed0', 1): (12.0, 4.0, 92.0),
    ('runs/a_seed1', 0): (18.0, 6.0, 94.0), ('runs/a_seed1', 1): (20.0, 8.0, 96.0),
    ('runs/b_seed0', 0): (1.0, 1.0, 99.0), ('runs/b_seed0', 1): (1.0, 1.0, 99.0),
    ('runs/b_seed1', 0): (3.0, 1.0, 97.0), ('runs/b_seed1', 1): (3.0, 1.0, 97.0),
}


def _config(output_dir):
  """Two consistency rows 'a' and 'b', two training runs each (the
  checkpoints of `_KNOWN`), evaluation seeds 0 and 1."""
  config = reproduce_config.get_config()
  config.seeds = (0, 1)
  config.output_dir = str(output_dir)
  config.table = ('a', 'b')
  for name in ('a', 'b'):
    config.methods[name] = reproduce_config._method(  # pylint: disable=protected-access
        'consistency', f'runs/{name}_seed{{training_seed}}', steps=1,
        training_seeds=(0, 1))
  return config


def _run(tmp_path, monkeypatch, max_accel=None):
  config = _config(tmp_path / 'out')
  if max_accel is not None:
    config.policy.max_accel = max_accel
  seen = []

  def fake_evaluate(eval_config):
    key = (eval_config.policy.checkpoint, eval_config.seed)
    seen.append((key, eval_config.output_dir))
    return _summary(*_KNOWN[key])

  monkeypatch.setattr(reproduce.pathlib.Path, 'exists', lambda self: True)
  out = reproduce.run(config, evaluate=fake_evaluate)
  return out, seen, tmp_path / 'out'


@pytest.fixture
def result(tmp_path, monkeypatch):
  return _run(tmp_path, monkeypatch)


def test_the_acceleration_limit_reaches_every_run_and_its_row(tmp_path,
                                                              monkeypatch):
  limits = []
  original = reproduce.evaluation_config

  def spy(*args, **kwargs):
    out = original(*args, **kwargs)
    limits.append(out.policy.max_accel)
    return out

  monkeypatch.setattr(reproduce, 'evaluation_config', spy)
  out, _, _ = _run(tmp_path, monkeypatch, max_accel=2.0)
  assert limits == [2.0] * len(_KNOWN)
  assert [out['methods'][name]['max_accel'] for name in ('a', 'b')] == [
      2.0, 2.0]


def test_every_training_run_is_evaluated_at_every_seed(result):
  _, seen, out = result
  assert sorted(key for key, _ in seen) == sorted(_KNOWN)
  # Each run writes to its own directory, so none resumes another's rows.
  assert len({path for _, path in seen}) == len(_KNOWN)
  assert str(out / 'a' / 'training_seed_1' / 'seed_0') in {p for _, p in seen}


def test_the_spread_is_over_training_runs(result):
  rows = result[0]['methods']
  a = rows['a']['all']['OR']
  # Run means over evaluation seeds: 11 and 19.
  assert a['values'] == [11.0, 19.0]
  assert a['mean'] == pytest.approx(15.0)
  assert a['std'] == pytest.approx(np.std([11.0, 19.0], ddof=1))
  # Within a run the evaluation seeds differ by 2: std sqrt(2).
  assert a['eval_std'] == pytest.approx(np.sqrt(2.0))
  per_seed = rows['a']['per_training_seed']
  assert [r['seed'] for r in per_seed] == [0, 1]
  assert per_seed[1]['all']['CR']['mean'] == pytest.approx(7.0)


def test_verdicts_name_a_best_only_beyond_twice_the_std(result):
  verdicts = reproduce.verdicts(result[0])
  # OR: b (2 ± 1.41) against a (15 ± 5.66): 13 > 2 x 5.66.
  assert verdicts['OR'] == {'best': 'b', 'behind': ['a']}
  # PR: a 93 ± 2.83 against b 98 ± 1.41: 5 <= 2 x 2.83, a tie.
  assert verdicts['PR'] == {'tie': ['a', 'b'], 'behind': []}


def test_the_committed_schema(result):
  _, _, out = result
  written = json.loads((out / 'reproduction.json').read_text())
  assert [row['method'] for row in written['rows']] == ['a', 'b']
  b = written['rows'][1]
  assert b['size'] == 'demo'
  assert b['per_training_seed'] == [
      {'seed': 0, 'OR': 1.0, 'CR': 1.0, 'PR': 99.0, 'mAR': 98.0,
       'eval_std': {'OR': 0.0, 'CR': 0.0, 'PR': 0.0}},
      {'seed': 1, 'OR': 3.0, 'CR': 1.0, 'PR': 97.0, 'mAR': 96.0,
       'eval_std': {'OR': 0.0, 'CR': 0.0, 'PR': 0.0}}]
  assert b['OR'] == {'mean': 2.0, 'std': pytest.approx(np.sqrt(2.0))}
  for field in ('command', 'commit', 'machine'):
    assert written[field]
  table = (out / 'reproduce.md').read_text()
  assert '| a | demo | 0, 1 | 15.00 ± 5.66 |' in table
  assert '- PR: tie for best: a, b\n' in table
  assert '- OR: best: b; behind by more than twice the std: a' in table


def test_a_checkpoint_without_its_seed_placeholder_is_an_error():
  method = reproduce_config._method('consistency', 'runs/a', steps=1,  # pylint: disable=protected-access
                                    training_seeds=(0, 1))
  with pytest.raises(ValueError, match='training_seed'):
    reproduce.training_runs(method)


def test_a_row_of_one_training_run_gets_no_verdict(result):
  rows = result[0]['methods']
  one_run = dict(rows['b'], per_training_seed=rows['b']['per_training_seed'][:1])
  assert reproduce.verdicts({'methods': {'a': rows['a'], 'b': one_run}}) == {}


def _read_back_config(tmp_path, earlier_dir):
  """The table of `_run` with method 'b' read from the earlier run's
  reproduce.json in `earlier_dir`."""
  config = _config(tmp_path / 'again')
  config.methods.b.results = (str(earlier_dir / 'reproduce.json'),)
  return config


def test_a_row_read_from_an_earlier_run_is_that_run_s_row(result, tmp_path,
                                                          monkeypatch):
  earlier, _, earlier_dir = result
  stamp = json.loads((earlier_dir / 'reproduce.json').read_text())
  stamp['provenance'] = {'command': 'an earlier command', 'commit': 'abc',
                         'machine': 'another machine'}
  (earlier_dir / 'reproduce.json').write_text(json.dumps(stamp))
  seen = []

  def fake_evaluate(eval_config):
    key = (eval_config.policy.checkpoint, eval_config.seed)
    seen.append(key)
    return _summary(*_KNOWN[key])

  monkeypatch.setattr(reproduce.pathlib.Path, 'exists', lambda self: True)
  again = reproduce.run(_read_back_config(tmp_path, earlier_dir),
                        evaluate=fake_evaluate)
  # Only 'a' was evaluated; 'b' is the earlier run's row, numbers and all.
  assert sorted({checkpoint for checkpoint, _ in seen}) == [
      'runs/a_seed0', 'runs/a_seed1']
  b = again['methods']['b']
  assert b['all'] == earlier['methods']['b']['all']
  assert b['provenance'] == [{
      'file': str(earlier_dir / 'reproduce.json'),
      'command': 'an earlier command', 'commit': 'abc',
      'machine': 'another machine'}]
  assert reproduce.verdicts(again) == reproduce.verdicts(earlier)
  written = json.loads((tmp_path / 'again' / 'reproduction.json').read_text())
  assert written['rows'][1]['provenance'][0]['machine'] == 'another machine'
  assert 'provenance' not in written['rows'][0]


def test_a_row_from_another_table_is_refused_by_file_and_field(
    result, tmp_path):
  _, _, earlier_dir = result
  config = _read_back_config(tmp_path, earlier_dir)
  config.seeds = (0, 1, 2)
  with pytest.raises(ValueError, match=r'methods\.b\.results=.*seeds is '
                                       r'\[0, 1\] there and \[0, 1, 2\]'):
    reproduce.read_row(config.methods.b.results[0], 'b', config,
                       reproduce.methods.get('consistency'))
  config = _read_back_config(tmp_path, earlier_dir)
  config.methods.b.steps = 10
  with pytest.raises(ValueError, match=r"methods\.b\.results=.*row 'b' has "
                                       r'steps=1, this config 10'):
    reproduce.read_row(config.methods.b.results[0], 'b', config,
                       reproduce.methods.get('consistency'))
  with pytest.raises(ValueError, match="no evaluated row 'c'"):
    reproduce.read_row(config.methods.b.results[0], 'c', config,
                       reproduce.methods.get('consistency'))
  with pytest.raises(FileNotFoundError, match='methods.b.results'):
    reproduce.read_row(str(tmp_path / 'absent.json'), 'b', config,
                       reproduce.methods.get('consistency'))


def test_training_runs_from_several_files_join_into_one_row(result,
                                                            tmp_path):
  """Each training seed of 'b' evaluated alone (as in two sittings), then
  read back together: the row of both runs evaluated at once."""
  both = result[0]['methods']['b']
  files = []
  for seed in (1, 0):  # the order of the files does not matter
    config = _config(tmp_path / f'sitting_{seed}')
    config.table = ('b',)
    config.methods.b.training_seeds = (seed,)
    reproduce.run(config, evaluate=lambda c: _summary(*_KNOWN[
        (c.policy.checkpoint, c.seed)]))
    files.append(str(tmp_path / f'sitting_{seed}' / 'reproduce.json'))
  config = _config(tmp_path / 'joined')
  joined = reproduce.read_rows(tuple(files), 'b', config,
                               reproduce.methods.get('consistency'))
  assert [run['seed'] for run in joined['per_training_seed']] == [0, 1]
  for k in ('OR', 'CR', 'PR'):
    assert joined['all'][k]['mean'] == pytest.approx(both['all'][k]['mean'])
    assert joined['all'][k]['std'] == pytest.approx(both['all'][k]['std'])
  assert [source['file'] for source in joined['provenance']] == files
  with pytest.raises(ValueError, match='repeat a training seed'):
    reproduce.read_rows((files[0], files[0]), 'b', config,
                        reproduce.methods.get('consistency'))


def test_the_recorded_command_can_be_pasted_back(monkeypatch):
  argv = ['evaluate', '--config', 'configs/reproduce.py',
          "--config.table=('mlp_decoder',)",
          '--config.methods.mlp_decoder.checkpoint=runs/x_seed{training_seed}']
  monkeypatch.setattr(reproduce.sys, 'argv', argv)
  command = reproduce.provenance()['command']
  assert shlex.split(command)[3:] == argv[1:]
