"""Determinism, split seeds, the CLI and multimodal families."""

import json
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from cplanner_jax.data import datatypes, reader
from cplanner_jax.scenarios import families, generate

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _leaves_equal(a, b):
  la, lb = (np.asarray(x) for x in (a, b))
  return la.shape == lb.shape and np.array_equal(la, lb)


def test_generate_one_is_deterministic(suite_config):
  a, info_a = generate.generate_one('unprotected_left', 'train', 5, 3,
                                    suite_config)
  b, info_b = generate.generate_one('unprotected_left', 'train', 5, 3,
                                    suite_config)
  import jax
  assert all(jax.tree.leaves(jax.tree.map(_leaves_equal, a, b)))
  assert info_a == info_b
  assert a.id == 'gen-tr-5-3-ul'
  assert generate.family_of(a.id) == 'unprotected_left'


def test_sparse_scenes_are_resampled(suite_config):
  """A candidate with fewer than `min_num_objects` objects is rejected
  before validation (here every one is: no scene has 129 objects)."""
  config = suite_config.copy_and_resolve_references()
  config.min_num_objects = config.max_num_objects + 1
  config.max_attempts = 2
  calls = []
  with pytest.raises(RuntimeError, match='too_few_objects.: 2'):
    generate.generate_one('cruise', 'train', 0, 0, config,
                          validate_fn=calls.append)
  assert not calls


def test_splits_use_disjoint_seed_streams(suite_config):
  draws = {}
  for split in generate.SPLITS:
    rng, mode_rng = generate.scenario_rngs(suite_config.version, split, 0, 0,
                                           0)
    draws[split] = rng.integers(0, 2**63, 4).tolist()
  assert len({tuple(v) for v in draws.values()}) == 3
  scen = {s: generate.generate_one('cruise', s, 0, 0, suite_config)[0]
          for s in ('train', 'test')}
  assert not np.array_equal(scen['train'].log_trajectory.x,
                            scen['test'].log_trajectory.x)
  assert scen['train'].id != scen['test'].id


def test_family_schedule_is_proportional():
  weights = {'cruise': 2.0, 'merge': 1.0, 'cut_in': 1.0}
  sched = generate.family_schedule(weights, 40)
  assert sched.count('cruise') == 20 and sched.count('merge') == 10
  assert sched[:4].count('cruise') == 2
  with pytest.raises(ValueError, match='unknown families'):
    generate.family_schedule({'flying': 1.0}, 3)


def test_cli_writes_identical_shards_and_manifest(tmp_path, suite_config):
  # In-process with one worker, then the CLI with two workers: byte-equal.
  a = tmp_path / 'a'
  generate.write_split('test', 6, 11, a, shards=2, workers=1,
                       config=suite_config)
  b = tmp_path / 'b'
  cmd = [sys.executable, '-m', 'cplanner_jax.scenarios.generate', '--split',
         'test', '--num-scenarios', '6', '--seed', '11', '--out', str(b),
         '--shards', '2', '--workers', '2']
  done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                        timeout=600)
  assert done.returncode == 0, done.stderr
  names = sorted(p.name for p in a.iterdir())
  assert names == ['manifest.json', 'test.tfrecord-00000-of-00002',
                   'test.tfrecord-00001-of-00002']
  for name in names:
    assert (a / name).read_bytes() == (b / name).read_bytes(), name
  manifest = json.loads((a / 'manifest.json').read_text())
  assert manifest['num_scenarios'] == 6 and manifest['seed'] == 11
  assert manifest['version'] == suite_config.version
  assert sum(manifest['families'].values()) == 6
  assert all(0 <= r < 1 for r in manifest['rejection_rate'].values())
  scenarios = list(reader.read_scenarios(f'{a}/test.tfrecord@2'))
  assert len(scenarios) == 6
  assert {s.id.rsplit('-', 1)[0] for s in scenarios} == {
      f'gen-te-11-{i}' for i in range(6)}
  # Refuses to write into a non-empty directory without --overwrite.
  again = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                         timeout=120)
  assert again.returncode != 0 and 'not empty' in again.stderr
  assert (a / names[1]).read_bytes() == (b / names[1]).read_bytes()


@pytest.mark.parametrize('args, message', [
    (['--num-scenarios', '0'], 'num-scenarios must be >= 1'),
    (['--shards', '9'], 'shards must be in'),
    (['--workers', '0'], 'workers must be >= 1'),
    (['--seed', '-1'], 'seed must be >= 0'),
])
def test_cli_rejects_bad_arguments(tmp_path, args, message):
  base = {'--split': 'train', '--num-scenarios': '3', '--seed': '0',
          '--out': str(tmp_path / 'o')}
  for k, v in zip(args[::2], args[1::2]):
    base[k] = v
  argv = [x for kv in base.items() for x in kv]
  with pytest.raises(SystemExit, match=message):
    generate.main(argv)
  assert not (tmp_path / 'o').exists() or not any((tmp_path / 'o').iterdir())


def test_cli_reports_its_own_program_name(capsys):
  with pytest.raises(SystemExit):
    generate.main(['--help'])
  assert capsys.readouterr().out.startswith(
      'usage: python -m cplanner_jax.scenarios.generate ')


def test_cli_rejects_unknown_split(capsys):
  with pytest.raises(SystemExit):
    generate.main(['--split', 'dev', '--num-scenarios', '1', '--seed', '0',
                   '--out', '/tmp/unused'])
  assert 'invalid choice' in capsys.readouterr().err


def _sdc_xy(scene_family, seed, mode):
  rng = np.random.default_rng(seed)
  scene = families.build(scene_family, rng, mode)
  from cplanner_jax.scenarios import assemble
  out = assemble.rollout_scene(scene)
  x, y, _, _, _ = assemble._trajectories(scene, out)
  return np.stack([x, y], -1), scene


@pytest.mark.parametrize('family', families.FAMILIES)
def test_modes_share_history_and_differ_in_future(family):
  """Near-identical starts, different expert futures: for each seed the two
  modes give the same frames 0..10 for every object, and the SDC's futures
  separate by more than 2 m for most seeds."""
  separated = 0
  seeds = range(6)
  for seed in seeds:
    (xy_a, scene_a), (xy_b, scene_b) = (_sdc_xy(family, seed, m)
                                        for m in families.MODES[family])
    assert len(scene_a.agents) == len(scene_b.agents)
    hist = slice(0, datatypes.CURRENT_TIME_INDEX + 1)
    np.testing.assert_allclose(xy_a[:, hist], xy_b[:, hist], atol=1e-9)
    gap = np.linalg.norm(xy_a[scene_a.sdc] - xy_b[scene_b.sdc], axis=-1)
    separated += gap.max() > 2.0
  # Yield-or-go families separate only when the borderline gap is the
  # binding constraint; measured over 20 other seeds: unprotected_left 85 %,
  # right_turn 45 % (its stop-controlled T variant rarely), u_turn 45 %,
  # merge 60 %, pass_stopped 80 % (blocked neighbour lane), lead_brake,
  # cut_in and cruise 95-100 %. Suite 2.0: parked_street and crosswalk 8
  # of 8. Suite 2.1 (seeds 0-19 unless said): stop_sign 26 of seeds 0-39,
  # all-way stops 17 of 20, two-way 9 of 20 (its SDC also takes turns with
  # the background cross traffic, which often binds in both modes);
  # pass_stopped 9 of 20 (13 of 20 on suite 2.0: most separations are 2-3.5
  # m, the threshold is near); freeway_merge 15 of 20. Suite 2.2 (side
  # streets), seeds 0-19: freeway_merge 16 (3 of seeds 0-5), pass_stopped
  # 9, merge 10, u_turn, cut_in, lead_brake, cruise, parked_street 20.
  minimum = {'right_turn': 2, 'u_turn': 2, 'merge': 2, 'pass_stopped': 2,
             'unprotected_left': 4, 'stop_sign': 3,
             'freeway_merge': 3}.get(family, 5)
  assert separated >= minimum, (family, separated)


def _raise_on_first_draw(monkeypatch, config, split, seed, index):
  """Makes `families.build` raise on attempt 0 of scenario `index` only.

  The candidate is recognised by its generator's state, so the failure
  follows the scenario's stream, not the order the builds are called in.
  """
  first = generate.scenario_rngs(config.version, split, seed, index, 0)[0]
  target = first.bit_generator.state
  real_build = families.build

  def build(family, rng, mode):
    if rng.bit_generator.state == target:
      raise RuntimeError(f'injected failure of scenario {index}')
    return real_build(family, rng, mode)

  monkeypatch.setattr(families, 'build', build)


def test_a_failing_candidate_is_resampled_from_its_own_stream(
    tmp_path, monkeypatch, suite_config):
  """A candidate that raises is resampled (attempt + 1), listed in the
  manifest by index with its error, and changes no other scenario; the
  result does not depend on which scenarios are generated with it."""
  from cplanner_jax.data import tfrecord, writer
  plain = [generate.generate_one(f, 'test', 11, i, suite_config)
           for i, f in enumerate(('unprotected_left', 'right_turn'))]
  # The injected failure must hit a candidate that would have been kept.
  assert plain[1][1]['attempts'] == 1
  _raise_on_first_draw(monkeypatch, suite_config, 'test', 11, 1)
  manifest = generate.write_split('test', 2, 11, tmp_path, shards=1,
                                  workers=1, config=suite_config)
  records = [r.data for r in tfrecord.iter_records(
      tmp_path / 'test.tfrecord-00000-of-00001')]
  assert records[0] == writer.encode_scenario(plain[0][0])
  assert records[1] != writer.encode_scenario(plain[1][0])
  alone, info = next(generate.generate('test', 1, 11, suite_config, start=1))
  assert records[1] == writer.encode_scenario(alone)
  assert info['attempts'] >= 2
  assert info['rejections']['build:RuntimeError'] == 1
  assert manifest['candidate_errors'] == [{
      'index': 1, 'family': 'right_turn', 'attempt': 0, 'stage': 'build',
      'error': 'RuntimeError: injected failure of scenario 1'}]
  assert manifest['rejection_reasons']['right_turn']['build:RuntimeError'] == 1
  assert manifest['rejection_rate']['right_turn'] > 0
  assert manifest['rejection_rate']['unprotected_left'] == 0
  written = json.loads((tmp_path / 'manifest.json').read_text())
  assert written['candidate_errors'] == manifest['candidate_errors']


def test_a_scenario_that_always_fails_ends_the_run_with_its_error(
    monkeypatch, suite_config):
  config = suite_config.copy_and_resolve_references()
  config.max_attempts = 3

  def build(family, rng, mode):
    raise KeyError('no such lane')

  monkeypatch.setattr(families, 'build', build)
  with pytest.raises(RuntimeError, match=r"rejected 3 times in a row.*"
                     r"'build:KeyError': 3.*last error: KeyError") as caught:
    generate.generate_one('cruise', 'train', 0, 0, config)
  assert isinstance(caught.value.__cause__, KeyError)


def test_a_road_crossing_itself_is_resampled(suite_config):
  """Validation seed 13, scenario 150 (lead_brake) drew a reference line
  with a -270 deg arc: its road crossed itself and the side streets' union
  raised GEOS's 'side location conflict'. Now that candidate is refused
  and the scenario resampled."""
  schedule = generate.family_schedule(dict(suite_config.family_weights), 151)
  assert schedule[150] == 'lead_brake'
  rng, _ = generate.scenario_rngs(suite_config.version, 'validation', 13,
                                  150, 0)
  with pytest.raises(ValueError, match='the road crosses itself'):
    families.build('lead_brake', rng, 'change')
  scenario, info = generate.generate_one('lead_brake', 'validation', 13, 150,
                                         suite_config)
  assert info['rejections']['build:corridor_map: the road crosses itself'] == 1
  assert info['errors'] == []
  assert scenario.id == 'gen-va-13-150-lb'
