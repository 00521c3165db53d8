"""`make demo` end to end on a tiny suite, with the committed checkpoint."""

import json

import pytest

from cplanner_jax import demo


@pytest.mark.slow
@pytest.mark.filterwarnings('ignore:os.fork')  # imageio-ffmpeg's ffmpeg
def test_demo_generates_evaluates_times_renders_and_reuses(tmp_path, capsys):
  runs = tuple(r for r in demo.RUNS
               if r[0] in ('expert_log', 'constant_velocity', 'consistency'))
  result = demo.run(4, tmp_path, workers=1, batch_size=4, runs=runs,
                    latency_runs=2)
  summaries = result['summaries']
  assert set(summaries) == {'expert_log (log)', 'constant_velocity (idm)',
                            'consistency (idm)'}
  for summary in summaries.values():
    assert summary['num_scenarios'] == 4
  # The suite guarantees a clean expert log against log-replay agents.
  reference = summaries['expert_log (log)']['all']
  assert reference['OR'] == 0.0 and reference['CR'] == 0.0
  assert reference['PR'] == pytest.approx(100.0)
  for run in ('expert_log', 'constant_velocity', 'consistency'):
    assert (tmp_path / 'eval' / run / 'summary.json').exists()
  assert [r['decoder_calls'] for r in result['latency']] == [1, 10]
  assert all(r['median_ms'] > 0 for r in result['latency'])
  assert result['video'].endswith(('.mp4', '.gif'))
  out = capsys.readouterr().out
  assert 'consistency (idm)' in out and 'DPM-Solver++ 10 steps' in out

  again = demo.run(4, tmp_path, workers=1, batch_size=4, runs=runs[:1],
                   latency_runs=0, video=False)
  out = capsys.readouterr().out
  assert 'reusing 4 generated scenarios' in out
  # The evaluator finds the first run's rows and resumes after them.
  assert again['summaries']['expert_log (log)']['num_resumed'] == 4
  # A split of another suite version is generated anew, and the rows
  # evaluated on it are not resumed.
  manifest = tmp_path / 'validation' / 'manifest.json'
  old = json.loads(manifest.read_text())
  manifest.write_text(json.dumps({**old, 'version': '0.0.1'}))
  fresh = demo.run(4, tmp_path, workers=1, batch_size=4, runs=runs[:1],
                   latency_runs=0, video=False)
  assert 'generating 4 validation scenarios' in capsys.readouterr().out
  assert fresh['summaries']['expert_log (log)']['num_resumed'] == 0
