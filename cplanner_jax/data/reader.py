"""Streaming readers of WOMD TFRecords (tf.Example or Scenario protos).

  for scenario in read_scenarios('training.tfrecord@1000'):
    ...

Both record kinds give identical pytrees (`Scenario`, unbatched, NumPy
leaves, padded to a `PaddingConfig`). No TensorFlow is imported.
"""

from __future__ import annotations

import dataclasses
import glob
import itertools
import os
import re
from typing import Iterator, Sequence

from cplanner_jax.data import datatypes
from cplanner_jax.data import tfrecord
from cplanner_jax.data import womd_example
from cplanner_jax.data import womd_scenario
from cplanner_jax.data._assemble import MapTruncation
from cplanner_jax.data.datatypes import PaddingConfig, Scenario
from cplanner_jax.data.errors import ScenarioReadError

__all__ = ['MapTruncation', 'ReadStats', 'ScenarioReadError', 'decode_record',
           'expand_spec', 'read_scenarios', 'RECORD_FORMATS']

RECORD_FORMATS = ('auto', 'example', 'scenario')
_SHARDED = re.compile(r'^(?P<prefix>.+)@(?P<count>\d+)$')
_GLOB_CHARS = re.compile(r'[*?[]')


@dataclasses.dataclass
class ReadStats:
  """Counters of one or more `read_scenarios` runs (pass one in to fill).

  Attributes:
    num_records: records met, good or bad.
    num_scenarios: scenarios yielded.
    num_skipped: bad records skipped (`skip_bad=True`); a broken length
      counts once and ends its file.
    errors: the message of every skipped record.
    formats: scenarios yielded per record kind, `{'example': n, ...}`.
    map_truncations: one `MapTruncation` (points kept/dropped per map type)
      per yielded scenario whose map exceeded `max_num_roadgraph_points`,
      in reading order.
  """

  num_records: int = 0
  num_scenarios: int = 0
  num_skipped: int = 0
  errors: list[str] = dataclasses.field(default_factory=list)
  formats: dict[str, int] = dataclasses.field(default_factory=dict)
  map_truncations: list[MapTruncation] = dataclasses.field(
      default_factory=list)


def shard_paths(prefix: str, num_shards: int) -> list[str]:
  """`prefix-00000-of-0000N`, ... : the files of the spec `prefix@N`."""
  return [f'{prefix}-{i:05d}-of-{num_shards:05d}' for i in range(num_shards)]


def expand_spec(spec: str | os.PathLike | Sequence) -> list[str]:
  """Files of a spec: a path, a glob (sorted), `path@N`, or a list of these.

  Raises:
    FileNotFoundError: naming the spec (and the missing shards) when it
      matches nothing.
  """
  if isinstance(spec, (list, tuple)):
    return [path for item in spec for path in expand_spec(item)]
  spec = os.fspath(spec)
  sharded = _SHARDED.match(spec)
  if sharded and not os.path.exists(spec):
    paths = shard_paths(sharded['prefix'], int(sharded['count']))
    missing = [p for p in paths if not os.path.isfile(p)]
    if missing:
      raise FileNotFoundError(
          f'{spec}: {len(missing)} of {len(paths)} shards missing, e.g. '
          f'{missing[0]}')
    return paths
  if _GLOB_CHARS.search(spec) and not os.path.exists(spec):
    paths = sorted(glob.glob(spec))
    if not paths:
      raise FileNotFoundError(f'{spec}: the glob matches no file')
    return paths
  if not os.path.isfile(spec):
    raise FileNotFoundError(f'{spec}: no such file')
  return [spec]


def file_stamps(paths) -> list:
  """`[(path, size, mtime_ns)]` of the existing files among `paths`: what a
  cache keyed on files compares, so that files rewritten at the same path
  (records regenerated, a checkpoint retrained) read as new."""
  stamps = []
  for path in paths:
    path = os.fspath(path)
    if os.path.isfile(path):
      stat = os.stat(path)
      stamps.append((path, stat.st_size, stat.st_mtime_ns))
  return stamps


def spec_stamps(spec) -> list:
  """`file_stamps` of a spec's files; [] when it matches nothing."""
  try:
    return file_stamps(expand_spec(spec))
  except FileNotFoundError:
    return []


def detect_format(data: bytes) -> str:
  """'example' or 'scenario' for one record's bytes.

  A tf.Example's only top-level field is 1 (length-delimited); a Scenario
  starts with `timestamps_seconds` (field 1 as doubles) or other fields.
  Parsing as a tf.Example and looking for `scenario/id` decides.
  """
  try:
    example = womd_example.parse(data)
  except ScenarioReadError:
    return 'scenario'
  return 'example' if womd_example.looks_like_example(example) else 'scenario'


def decode_record(data: bytes, padding: PaddingConfig = PaddingConfig(),
                  record_format: str = 'auto') -> tuple[Scenario, str]:
  """One record's bytes -> (`Scenario`, the record kind it was)."""
  scenario, kind, _ = _decode_record(data, padding, record_format)
  return scenario, kind


def _decode_record(data: bytes, padding: PaddingConfig, record_format: str
                   ) -> tuple[Scenario, str, MapTruncation | None]:
  _check_format(record_format)
  kind = detect_format(data) if record_format == 'auto' else record_format
  if kind == 'example':
    scenario, truncation = womd_example.decode(data, padding)
    return scenario, kind, truncation
  raw = womd_scenario.parse(data)
  if record_format == 'auto' and not womd_scenario.looks_like_scenario(raw):
    raise ScenarioReadError('record', (
        'neither a tf.Example with scenario/id nor a Scenario proto with '
        'scenario_id and timestamps_seconds'))
  scenario, truncation = womd_scenario.decode(raw, padding)
  return scenario, kind, truncation


def read_scenarios(spec, *, padding: PaddingConfig = PaddingConfig(),
                   record_format: str = 'auto', skip_bad: bool = False,
                   stats: ReadStats | None = None) -> Iterator[Scenario]:
  """Streams the scenarios of every record of every file of `spec`.

  Args:
    spec: a file, a glob, a sharded spec `path@N`, or a list of them.
    padding: the fixed sizes of the output.
    record_format: 'example', 'scenario', or 'auto' (decided per record).
    skip_bad: skip (and count in `stats`) bad records instead of raising.
      A record whose data fails its CRC is skipped alone; a broken length
      field or a truncated record ends its file.
    stats: filled while iterating.

  Returns:
    A lazy iterator of unbatched `Scenario`s with NumPy leaves, in file then
    record order. While iterating it raises `ScenarioReadError` (unless
    `skip_bad`) naming the file, the record index and the field: truncated
    record, bad CRC, missing or wrongly shaped feature, unknown object /
    map type / signal state.

  Raises:
    FileNotFoundError: at call time, when the spec matches no file.
    ValueError: an unknown `record_format`.
  """
  _check_format(record_format)
  # Checked now, not at the first `next`: a bad spec fails where it is given.
  paths = expand_spec(spec)
  stats = ReadStats() if stats is None else stats
  return (scenario for _, scenario in _iterate(
      paths, [0] * len(paths), padding, record_format, skip_bad, stats))


def read_indexed_scenarios(spec, *, part: int = 0, num_parts: int = 1,
                           padding: PaddingConfig = PaddingConfig(),
                           record_format: str = 'auto',
                           skip_bad: bool = False,
                           stats: ReadStats | None = None
                           ) -> Iterator[tuple[int, Scenario]]:
  """`(index, scenario)` of the files `part::num_parts` of `spec`, for one
  of `num_parts` readers (processes) that share a spec file by file.

  `index` is the record's position in the whole spec: every record of the
  files before it counts (`tfrecord.count_records`, bad records included),
  so the parts number their scenarios as one reader of every file would,
  and a skipped record leaves the others' indices unchanged. Other
  arguments and errors: as `read_scenarios`.
  """
  _check_format(record_format)
  if not 0 <= part < num_parts:
    raise ValueError(f'part {part} of {num_parts}: expected 0 <= part < '
                     'num_parts')
  paths = expand_spec(spec)
  offsets = list(itertools.accumulate(
      (tfrecord.count_records(p) for p in paths[:-1]), initial=0))
  stats = ReadStats() if stats is None else stats
  return _iterate(paths[part::num_parts], offsets[part::num_parts],
                  padding, record_format, skip_bad, stats)


def _check_format(record_format: str) -> None:
  if record_format not in RECORD_FORMATS:
    raise ValueError(f'record_format must be one of {RECORD_FORMATS}, got '
                     f'{record_format!r}')


def _iterate(paths, offsets, padding, record_format, skip_bad,
             stats: ReadStats) -> Iterator[tuple[int, Scenario]]:
  for path, offset in zip(paths, offsets):
    records = tfrecord.iter_records(path, yield_bad=skip_bad)
    while True:
      try:
        record = next(records)
      except StopIteration:
        break
      except tfrecord.TFRecordError as e:
        if not skip_bad:
          raise
        stats.num_records += 1
        _skip(stats, e)
        break  # the framing is lost for the rest of this file
      stats.num_records += 1
      try:
        if record.error is not None:
          raise record.error
        scenario, kind, truncation = _decode_record(record.data, padding,
                                                    record_format)
      except ScenarioReadError as e:
        located = e.located(path, record.index)
        if not skip_bad:
          raise located from e
        _skip(stats, located)
        continue
      stats.num_scenarios += 1
      stats.formats[kind] = stats.formats.get(kind, 0) + 1
      if truncation is not None:
        stats.map_truncations.append(truncation)
      yield int(offset) + record.index, scenario


def _skip(stats: ReadStats, error: ScenarioReadError) -> None:
  stats.num_skipped += 1
  stats.errors.append(str(error))


def read_all(spec, **kwargs) -> list[Scenario]:
  """`list(read_scenarios(spec, **kwargs))`."""
  return list(read_scenarios(spec, **kwargs))


def read_batch(spec, **kwargs) -> Scenario:
  """All scenarios of `spec` stacked into one `[B, ...]` batch."""
  return datatypes.stack_scenarios(read_all(spec, **kwargs))
