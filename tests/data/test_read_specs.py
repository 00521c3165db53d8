"""Files, globs, sharded specs `path@N`, and mixed record kinds."""

import pytest

from cplanner_jax.data import reader
from cplanner_jax.data import testing
from cplanner_jax.data import tfrecord
from cplanner_jax.data import writer

PADDING = testing.SMALL_PADDING


@pytest.fixture(scope='module')
def scenarios():
  return [testing.random_scenario(100 + i) for i in range(5)]


def _ids(scenarios):
  return [s.id for s in scenarios]


def test_sharded_spec(scenarios, tmp_path):
  prefix = tmp_path / 'train.tfrecord'
  paths = writer.write_sharded(prefix, scenarios, 3,
                               record_format='scenario')
  assert [p.rsplit('/', 1)[1] for p in paths] == [
      'train.tfrecord-00000-of-00003', 'train.tfrecord-00001-of-00003',
      'train.tfrecord-00002-of-00003']
  assert reader.expand_spec(f'{prefix}@3') == paths
  back = reader.read_all(f'{prefix}@3', padding=PADDING)
  # Round robin: shard 0 holds scenarios 0 and 3, shard 1 1 and 4, ...
  assert _ids(back) == _ids([scenarios[i] for i in (0, 3, 1, 4, 2)])
  for got in back:
    want = next(s for s in scenarios if s.id == got.id)
    testing.assert_scenarios_equal(got, want)


def test_missing_shard(scenarios, tmp_path):
  prefix = tmp_path / 'x'
  paths = writer.write_sharded(prefix, scenarios, 2)
  (tmp_path / paths[1]).unlink()
  with pytest.raises(FileNotFoundError, match='1 of 2 shards missing'):
    reader.expand_spec(f'{prefix}@2')


def test_glob_and_list(scenarios, tmp_path):
  writer.write_scenarios(tmp_path / 'b.tfrecord', scenarios[2:])
  writer.write_scenarios(tmp_path / 'a.tfrecord', scenarios[:2],
                         record_format='scenario')
  (tmp_path / 'other.txt').write_text('not a record')
  back = reader.read_all(str(tmp_path / '*.tfrecord'), padding=PADDING)
  assert _ids(back) == _ids(scenarios)  # sorted: a then b
  listed = reader.read_all([tmp_path / 'b.tfrecord', tmp_path / 'a.tfrecord'],
                           padding=PADDING)
  assert _ids(listed) == _ids(scenarios[2:] + scenarios[:2])
  with pytest.raises(FileNotFoundError, match='matches no file'):
    reader.expand_spec(str(tmp_path / '*.nothing'))
  with pytest.raises(FileNotFoundError, match='no such file'):
    reader.expand_spec(tmp_path / 'absent')


def test_auto_detects_the_kind_per_record(scenarios, tmp_path):
  path = tmp_path / 'mixed'
  tfrecord.write_records(path, [
      writer.encode_scenario(scenarios[0], 'example'),
      writer.encode_scenario(scenarios[1], 'scenario'),
      writer.encode_scenario(scenarios[2], 'example')])
  stats = reader.ReadStats()
  back = list(reader.read_scenarios(path, padding=PADDING, stats=stats))
  assert stats.formats == {'example': 2, 'scenario': 1}
  for got, want in zip(back, scenarios):
    testing.assert_scenarios_equal(got, want)


def test_reading_is_lazy(scenarios, tmp_path):
  path = tmp_path / 'lazy'
  writer.write_scenarios(path, scenarios)
  stats = reader.ReadStats()
  iterator = reader.read_scenarios(path, padding=PADDING, stats=stats)
  next(iterator)
  assert stats.num_records == 1


def test_bad_format_argument(tmp_path):
  with pytest.raises(ValueError, match='record_format'):
    reader.read_scenarios(tmp_path, record_format='json')
  with pytest.raises(FileNotFoundError):
    reader.read_scenarios(tmp_path / 'absent@4')
  with pytest.raises(ValueError, match='record_format'):
    writer.write_scenarios(tmp_path / 'x', [], record_format='auto')


def test_parts_of_a_spec_number_their_scenarios_as_one_reader(scenarios,
                                                              tmp_path):
  encoded = [writer.encode_scenario(s) for s in scenarios]
  shards = [[encoded[0], b'\x0a\x03not a proto', encoded[1]], [encoded[2]],
            [], encoded[3:]]
  for i, records in enumerate(shards):
    tfrecord.write_records(tmp_path / f'e.tfrecord-{i:05d}-of-00004',
                           records)
  spec = str(tmp_path / 'e.tfrecord@4')
  read = lambda part, parts: [
      (i, s.id) for i, s in reader.read_indexed_scenarios(
          spec, part=part, num_parts=parts, padding=PADDING, skip_bad=True)]
  whole = read(0, 1)
  # The bad record keeps its place: the scenario after it is number 2.
  assert whole == list(zip([0, 2, 3, 4, 5], _ids(scenarios)))
  for parts in (2, 3, 5):
    pieces = [read(p, parts) for p in range(parts)]
    assert sorted(x for piece in pieces for x in piece) == whole, parts
  with pytest.raises(ValueError, match='part 2 of 2'):
    reader.read_indexed_scenarios(spec, part=2, num_parts=2)
