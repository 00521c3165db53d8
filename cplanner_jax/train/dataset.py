"""The training dataset: a TFDS builder over any scenario reader path.

    builder = ScenarioDatasetBuilder(
        data_dir='data_cache/tfds', sources={'train': 'out/train/*.tfrecord*'},
        tokenizer=TokenizerConfig())
    builder.download_and_prepare()           # streams; no TensorFlow
    source = builder.as_data_source('train')  # random access, for grain

One example per scenario, in TFDS's array_record format: the padded fields
the train step needs (`TrainingScenario`: the log, the object metadata and
the id) plus the tokenizer's static rectangles from `build_static`. Tokens
are never stored: the jitted train step builds its states from the log (or
from the simulator) and tokenizes them itself (`samples.py`). The roadgraph
points are not stored either: training sees the map only through the static
road rectangles, and closed-loop validation reads whole scenarios through
the evaluator.

The TFDS builder config's name is a hash of everything an example depends
on (sources, record format, padding, tokenizer), so a changed config builds
a new dataset beside the old one instead of reusing stale examples.
Building streams scenarios one at a time through `cplanner_jax.data.reader`;
TFDS's writer spills to disk past its memory buffer, so memory stays
bounded for WOMD's 487k scenarios.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from typing import Any, Mapping

import jax
import numpy as np
import tensorflow_datasets as tfds
from flax import struct

from cplanner_jax.data import datatypes
from cplanner_jax.data import reader
from cplanner_jax.tokenize import config as tokenize_config
from cplanner_jax.tokenize import static as static_lib
from cplanner_jax.tokenize.config import TokenizerConfig

# Bump when the stored fields change.
FORMAT_VERSION = '1.0.0'


@struct.dataclass
class TrainingScenario:
  """What the train step reads of one scenario (any leading batch dims).

  Attributes:
    scenario_id: `[..., SCENARIO_ID_BYTES]` uint8.
    log_trajectory: `[..., N, T]`.
    object_metadata: `[..., N]`.
    static: the tokenizer's static inputs (`build_static`).
  """

  scenario_id: Any
  log_trajectory: datatypes.Trajectory
  object_metadata: datatypes.ObjectMetadata
  static: static_lib.TokenizerStatic

  @property
  def batch_shape(self) -> tuple[int, ...]:
    return tuple(np.shape(self.object_metadata.is_sdc)[:-1])


def training_scenario(scenario: datatypes.Scenario,
                      tokenizer: TokenizerConfig) -> TrainingScenario:
  """The stored example of one unbatched scenario (NumPy leaves)."""
  scenario = jax.tree.map(np.asarray, scenario)
  return TrainingScenario(
      scenario_id=scenario.scenario_id,
      log_trajectory=scenario.log_trajectory,
      object_metadata=scenario.object_metadata,
      static=static_lib.build_static(scenario, tokenizer))


def _feature_name(path) -> str:
  return '.'.join(str(getattr(k, 'name', getattr(k, 'key', k))) for k in path)


def template(padding: datatypes.PaddingConfig,
             tokenizer: TokenizerConfig) -> TrainingScenario:
  """A zero example with the shapes and dtypes of `padding` and `tokenizer`
  (its tree structure decodes stored examples)."""
  scenario = _zero_scenario(padding)
  return training_scenario(scenario, tokenizer)


def _zero_scenario(padding: datatypes.PaddingConfig) -> datatypes.Scenario:
  n, t = padding.max_num_objects, padding.num_frames
  f32 = lambda *s: np.zeros(s, np.float32)
  # build_static needs an SDC with a logged path: object 0 drives along x.
  x, valid = f32(n, t), np.zeros((n, t), bool)
  x[0], valid[0] = np.arange(t, dtype=np.float32), True
  traj = datatypes.Trajectory(
      x=x, y=f32(n, t), z=f32(n, t), vel_x=f32(n, t),
      vel_y=f32(n, t), yaw=f32(n, t), valid=valid,
      timestamp_micros=np.zeros((n, t), np.int32), length=f32(n, t),
      width=f32(n, t), height=f32(n, t))
  is_sdc = np.zeros(n, bool)
  is_sdc[0] = True
  meta = datatypes.ObjectMetadata(
      ids=np.zeros(n, np.int32), object_types=np.zeros(n, np.int32),
      is_sdc=is_sdc, is_modeled=np.zeros(n, bool),
      is_valid=np.zeros(n, bool), objects_of_interest=np.zeros(n, bool),
      is_controlled=np.zeros(n, bool))
  r = 1
  roadgraph = datatypes.RoadgraphPoints(
      x=f32(r), y=f32(r), z=f32(r), dir_x=f32(r), dir_y=f32(r),
      dir_z=f32(r), types=np.zeros(r, np.int32), ids=np.zeros(r, np.int32),
      valid=np.zeros(r, bool))
  lights = datatypes.TrafficLights(
      x=f32(1, t), y=f32(1, t), z=f32(1, t), state=np.zeros((1, t), np.int32),
      lane_ids=np.zeros((1, t), np.int32), valid=np.zeros((1, t), bool))
  return datatypes.Scenario(
      scenario_id=np.zeros(datatypes.SCENARIO_ID_BYTES, np.uint8),
      log_trajectory=traj, object_metadata=meta, roadgraph_points=roadgraph,
      log_traffic_light=lights)


def to_features(example: TrainingScenario) -> dict[str, np.ndarray]:
  """The flat `{feature name: array}` TFDS stores."""
  return {_feature_name(path): np.asarray(leaf) for path, leaf in
          jax.tree_util.tree_leaves_with_path(example)}


def from_features(features: Mapping[str, Any],
                  like: TrainingScenario) -> TrainingScenario:
  """Inverse of `to_features`, with the tree structure of `like`.

  Works on one example or on a batch (leading axes are kept).
  """
  paths, treedef = jax.tree_util.tree_flatten_with_path(like)
  names = [_feature_name(path) for path, _ in paths]
  missing = [n for n in names if n not in features]
  if missing:
    raise KeyError(f'training dataset example lacks features {missing}: it '
                   'was built by another version; rebuild it')
  return jax.tree_util.tree_unflatten(
      treedef, [np.asarray(features[n]) for n in names])


def _features_dict(example: TrainingScenario) -> tfds.features.FeaturesDict:
  return tfds.features.FeaturesDict({
      name: tfds.features.Tensor(
          shape=value.shape, dtype=value.dtype,
          encoding=tfds.features.Encoding.ZLIB)
      for name, value in to_features(example).items()})


def dataset_key(sources: Mapping[str, str], record_format: str,
                padding: datatypes.PaddingConfig,
                tokenizer: TokenizerConfig) -> str:
  """A short hash of everything the stored examples depend on: the
  sources' files themselves too (size and modification time), so that
  records regenerated at the same path (a new suite version) are built
  anew rather than read stale from the cache."""
  spec = {'format_version': FORMAT_VERSION,
          'sources': {k: str(v) for k, v in sorted(sources.items())},
          'files': {k: reader.spec_stamps(v)
                    for k, v in sorted(sources.items())},
          'record_format': record_format,
          'padding': dataclasses.asdict(padding),
          'tokenizer': dataclasses.asdict(tokenizer)}
  digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode())
  return 'd' + digest.hexdigest()[:12]


class ScenarioDatasetBuilder(tfds.core.GeneratorBasedBuilder):
  """TFDS builder of `TrainingScenario` examples from reader paths.

  Args:
    data_dir: where TFDS writes (`<data_dir>/scenario_dataset_builder/<key>/`).
    sources: `{split name: reader spec}` (a file, glob or `path@N` of
      generated or real WOMD records).
    tokenizer: the layout the static rectangles are built for.
    padding: scenario padding (WOMD's by default).
    record_format: 'auto' | 'example' | 'scenario'.
  """

  VERSION = tfds.core.Version(FORMAT_VERSION)

  def __init__(self, *, data_dir: str, sources: Mapping[str, str],
               tokenizer: TokenizerConfig = TokenizerConfig(),
               padding: datatypes.PaddingConfig = datatypes.PaddingConfig(),
               record_format: str = 'auto', **kwargs):
    if not sources:
      raise ValueError('ScenarioDatasetBuilder: no sources given')
    self._sources = {k: str(v) for k, v in sources.items()}
    self._tokenizer = tokenize_config.require(tokenizer,
                                              'ScenarioDatasetBuilder')
    self._padding = padding
    self._record_format = record_format
    key = dataset_key(self._sources, record_format, padding, self._tokenizer)
    config = tfds.core.BuilderConfig(
        name=key, description=json.dumps(self._sources))
    kwargs.setdefault('file_format', 'array_record')
    super().__init__(data_dir=data_dir, config=config, **kwargs)
    self.stats: dict[str, reader.ReadStats] = {}

  @property
  def template(self) -> TrainingScenario:
    return template(self._padding, self._tokenizer)

  def _info(self) -> tfds.core.DatasetInfo:
    metadata = tfds.core.MetadataDict(
        sources=self._sources, record_format=self._record_format,
        tokenizer=dataclasses.asdict(self._tokenizer),
        padding=dataclasses.asdict(self._padding))
    return tfds.core.DatasetInfo(
        builder=self, description=__doc__.splitlines()[0],
        features=_features_dict(self.template), metadata=metadata,
        # Grain shuffles at read time; keeping the reader's order makes a
        # build reproducible and its examples traceable to their records.
        disable_shuffling=True)

  def _split_generators(self, dl_manager):
    del dl_manager
    return {split: self._generate_examples(split, spec)
            for split, spec in self._sources.items()}

  def _generate_examples(self, split: str, spec: str):
    stats = self.stats.setdefault(split, reader.ReadStats())
    scenarios = reader.read_scenarios(
        spec, padding=self._padding, record_format=self._record_format,
        skip_bad=True, stats=stats)
    for index, scenario in enumerate(scenarios):
      datatypes.check_scenario(scenario)
      yield f'{index:010d}', to_features(
          training_scenario(scenario, self._tokenizer))
    if not stats.num_scenarios:
      raise ValueError(f'training dataset split {split!r}: no scenario was '
                       f'read from {spec!r} ({stats.num_skipped} record(s) '
                       'failed to load)')


def prepare(data_dir: str, sources: Mapping[str, str],
            tokenizer: TokenizerConfig,
            padding: datatypes.PaddingConfig = datatypes.PaddingConfig(),
            record_format: str = 'auto') -> ScenarioDatasetBuilder:
  """The builder of these sources, built first if it is not on disk yet."""
  builder = ScenarioDatasetBuilder(
      data_dir=data_dir, sources=sources, tokenizer=tokenizer,
      padding=padding, record_format=record_format)
  builder.download_and_prepare()
  return builder
