"""The TFDS builder: round trip, no TensorFlow, and in-graph tokens."""

import importlib.util
import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from cplanner_jax import tokenize
from cplanner_jax.data import datatypes
from cplanner_jax.data import reader
from cplanner_jax.sim import agents
from cplanner_jax.sim import dynamics
from cplanner_jax.sim import env
from cplanner_jax.sim.config import SimConfig
from cplanner_jax.train import dataset as dataset_lib
from cplanner_jax.train import loader as loader_lib
from cplanner_jax.train import samples as samples_lib
from cplanner_jax.train import trainer
from tests.train import train_helpers


def _builder(config):
  return trainer.prepare_dataset(
      config.data, tokenize.TokenizerConfig.from_config(config.tokenizer),
      datatypes.PaddingConfig.from_section(config.data))


def test_builder_round_trips_a_generated_shard(train_config):
  builder = _builder(train_config)
  source = builder.as_data_source('train')
  scenarios = list(reader.read_scenarios(train_config.data.train_path))
  assert len(source) == len(scenarios) == train_helpers.NUM_SCENARIOS
  tokenizer = tokenize.TokenizerConfig.from_config(train_config.tokenizer)
  for index in (0, len(scenarios) - 1):
    stored = dataset_lib.from_features(source[index], builder.template)
    expected = dataset_lib.training_scenario(scenarios[index], tokenizer)
    assert (jax.tree.structure(stored) == jax.tree.structure(expected))
    for got, want in zip(jax.tree.leaves(stored), jax.tree.leaves(expected)):
      np.testing.assert_array_equal(got, want)
      assert got.dtype == want.dtype
  info = builder.info.metadata
  assert info['tokenizer'] == tokenizer.to_dict() or dict(
      info['tokenizer']) == {k: (list(v) if isinstance(v, tuple) else v)
                             for k, v in tokenizer.to_dict().items()}


def test_a_changed_tokenizer_is_a_new_dataset():
  base = dict(sources={'train': 'a'}, record_format='auto',
              padding=datatypes.PaddingConfig())
  a = dataset_lib.dataset_key(tokenizer=tokenize.TokenizerConfig(), **base)
  b = dataset_lib.dataset_key(
      tokenizer=tokenize.TokenizerConfig(rdp_epsilon=0.25), **base)
  assert a != b


def test_regenerated_records_are_a_new_dataset(tmp_path):
  """Records rewritten at the same path (a new suite version) must not be
  read stale from the cache: the key follows the files, not the path."""
  source = tmp_path / 'train.tfrecord'
  source.write_bytes(b'first')
  base = dict(sources={'train': str(source)}, record_format='auto',
              padding=datatypes.PaddingConfig(),
              tokenizer=tokenize.TokenizerConfig())
  first = dataset_lib.dataset_key(**base)
  assert dataset_lib.dataset_key(**base) == first
  stat = source.stat()
  # Another size at the same modification time ...
  source.write_bytes(b'second, longer')
  os.utime(source, ns=(stat.st_atime_ns, stat.st_mtime_ns))
  assert source.stat().st_mtime_ns == stat.st_mtime_ns
  resized = dataset_lib.dataset_key(**base)
  assert resized != first
  # ... and the same size at another modification time each change it.
  os.utime(source, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
  assert dataset_lib.dataset_key(**base) not in (first, resized)


_NO_TF = '''
import importlib.util
import sys
# TensorFlow is absent from this environment (not a dependency); etils and
# TFDS probe for it with find_spec, which then says so.
assert importlib.util.find_spec('tensorflow') is None
from cplanner_jax.train import dataset, loader
builder = dataset.prepare(sys.argv[2], {'train': sys.argv[1]},
                          dataset.TokenizerConfig())
batches = loader.make_loader(builder, 'train', batch_size=3, seed=0,
                             process_index=0, process_count=1)
batch = next(batches)
assert batch.object_metadata.is_sdc.shape == (3, 128), batch
loaded = sorted(m for m in sys.modules if m.split('.')[0] == 'tensorflow')
assert not loaded, loaded
print('ok')
'''


def test_builder_and_loader_work_without_tensorflow(train_split, tmp_path):
  if importlib.util.find_spec('tensorflow') is not None:
    pytest.skip('TensorFlow is installed here; the check needs it absent')
  done = subprocess.run(
      [sys.executable, '-c', _NO_TF, train_split, str(tmp_path / 'tfds')],
      capture_output=True, text=True, timeout=300)
  assert done.returncode == 0, done.stderr[-3000:]
  assert done.stdout.strip().endswith('ok')


def test_loader_resumes_at_the_same_batch(train_config):
  builder = _builder(train_config)
  make = lambda: loader_lib.make_loader(builder, 'train', batch_size=4,
                                        seed=3, read_threads=1)
  first = make()
  for _ in range(4):  # past the end of the first epoch (12 / 4 = 3)
    next(first)
  state = first.get_state()
  expected = [next(first).scenario_id for _ in range(2)]
  resumed = make()
  resumed.set_state(state)
  for want in expected:
    np.testing.assert_array_equal(next(resumed).scenario_id, want)


def _log_replay_state(scenario, frame):
  """The simulator's own state at `frame` under log replay, stepped there
  from the reset by the environment with the expert ego. Objects enter as
  the log has them (the training state is the log's, whatever a closed-loop
  environment's entry rule)."""
  config = SimConfig(agents='log', allow_new_objects=True,
                     num_steps=frame - datatypes.CURRENT_TIME_INDEX)
  policy = agents.make_expert_policy(dynamics.DeltaLocal())
  out = env.rollout(env.reset(scenario, config), policy=policy, params=None,
                    rng=jax.random.PRNGKey(0), config=config)
  return out.final_state


def test_in_graph_tokens_equal_the_tokenizer_at_the_same_frames(
    train_config):
  builder = _builder(train_config)
  source = builder.as_data_source('train')
  stored = [dataset_lib.from_features(source[i], builder.template)
            for i in range(2)]
  batch = jax.tree.map(lambda *a: np.stack(a), *stored)
  # Log replay (perturbation off): tests/train/test_samples.py checks the
  # states off the log.
  config = dataclasses_replace(train_helpers.sample_config(train_config),
                               frames_per_scenario=3,
                               perturbation=samples_lib.PerturbationConfig())
  samples = jax.jit(samples_lib.make_samples, static_argnums=2)(
      batch, jax.random.PRNGKey(1), config)
  scenarios = list(reader.read_scenarios(train_config.data.train_path))[:2]
  tokenizer = config.tokenizer
  checked = 0
  for b, scenario in enumerate(scenarios):
    static = tokenize.build_static(scenario, tokenizer)
    for f in range(config.frames_per_scenario):
      frame = int(samples.frames[b, f])
      if frame == datatypes.CURRENT_TIME_INDEX:
        state = env.reset(scenario, SimConfig(agents='log',
                                              allow_new_objects=True))
      else:
        state = _log_replay_state(scenario, frame)
      assert int(state.timestep) == frame
      expected = tokenize.tokenize(state, static, tokenizer)
      got = jax.tree.map(lambda a: a[b, f], samples.observation)
      _assert_tokens_close(got.tokens, expected.tokens, yaw_column=4)
      _assert_tokens_close(got.route, expected.route, yaw_column=2)
      for name in ('types', 'mask', 'route_mask'):
        np.testing.assert_array_equal(getattr(got, name),
                                      getattr(expected, name))
      checked += 1
  assert checked == 6


def _assert_tokens_close(got, expected, yaw_column, atol=1e-5):
  """Equal features; yaw (/ pi, in [-1, 1)) compared on the circle: a
  heading a float's rounding from pi reads just under 1 one way and -1 the
  other (jitted float32 against eager)."""
  got, expected = np.asarray(got), np.asarray(expected)
  others = np.arange(got.shape[-1]) != yaw_column
  np.testing.assert_allclose(got[..., others], expected[..., others],
                             atol=atol)
  turn = got[..., yaw_column] - expected[..., yaw_column]
  np.testing.assert_allclose((turn + 1.0) % 2.0 - 1.0, 0.0, atol=atol)


def dataclasses_replace(obj, **changes):
  import dataclasses  # pylint: disable=g-import-not-at-top
  return dataclasses.replace(obj, **changes)
