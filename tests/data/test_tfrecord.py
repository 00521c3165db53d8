"""TFRecord framing: CRCs, round trip, truncation and corruption."""

import os
import struct

import google_crc32c
import pytest

from cplanner_jax.data import tfrecord


def test_masked_crc_known_values():
  # CRC-32C check value of the standard test string (RFC 3720 B.4).
  assert google_crc32c.value(b'123456789') == 0xE3069283
  # crc32c(b'') == 0, so its mask is the mask delta alone.
  assert tfrecord.masked_crc32c(b'') == 0xA282EAD8
  # 0xE3069283 rotated right by 15 bits is 0x2507C60D; plus the delta.
  assert tfrecord.masked_crc32c(b"123456789") == 0xC78AB0E5


def test_encode_record_layout():
  framed = tfrecord.encode_record(b'abc')
  assert len(framed) == 8 + 4 + 3 + 4
  assert struct.unpack('<Q', framed[:8]) == (3,)
  assert struct.unpack('<I', framed[8:12]) == (
      tfrecord.masked_crc32c(framed[:8]),)
  assert framed[12:15] == b'abc'
  assert struct.unpack('<I', framed[15:]) == (tfrecord.masked_crc32c(b'abc'),)


def test_write_then_iterate(tmp_path):
  payloads = [b'', b'x', os.urandom(1000), b'last']
  path = tmp_path / 'r.tfrecord'
  assert tfrecord.write_records(path, payloads) == 4
  records = list(tfrecord.iter_records(path))
  assert [r.data for r in records] == payloads
  assert [r.index for r in records] == [0, 1, 2, 3]
  assert all(r.path == str(path) and r.error is None for r in records)
  assert path.stat().st_size == sum(16 + len(p) for p in payloads)


@pytest.mark.womd
def test_real_record_framing(womd_example_path):
  (record,) = list(tfrecord.iter_records(womd_example_path))
  assert 16 + len(record.data) == os.path.getsize(womd_example_path)


def _three_records(tmp_path):
  path = tmp_path / 'three.tfrecord'
  tfrecord.write_records(path, [b'a' * 10, b'b' * 20, b'c' * 30])
  return path, bytearray(path.read_bytes())


def test_truncated_data(tmp_path):
  path, raw = _three_records(tmp_path)
  path.write_bytes(raw[:-5])
  records = tfrecord.iter_records(path)
  assert next(records).data == b'a' * 10
  assert next(records).data == b'b' * 20
  with pytest.raises(tfrecord.TFRecordError, match='record 2') as info:
    next(records)
  assert (info.value.field, info.value.index) == ('data', 2)
  assert str(path) in str(info.value)


def test_truncated_header(tmp_path):
  path, raw = _three_records(tmp_path)
  path.write_bytes(raw + b'\x01\x02\x03')
  with pytest.raises(tfrecord.TFRecordError) as info:
    list(tfrecord.iter_records(path))
  assert (info.value.field, info.value.index) == ('length', 3)


def test_bad_length_crc(tmp_path):
  path, raw = _three_records(tmp_path)
  raw[26 + 8] ^= 0xFF  # the length CRC of record 1 (record 0 is 26 bytes)
  path.write_bytes(raw)
  with pytest.raises(tfrecord.TFRecordError) as info:
    list(tfrecord.iter_records(path))
  assert (info.value.field, info.value.index) == ('length_crc', 1)


def test_bad_data_crc_raises_or_is_yielded(tmp_path):
  path, raw = _three_records(tmp_path)
  raw[26 + 12 + 5] ^= 0x01  # a data byte of record 1
  path.write_bytes(raw)
  with pytest.raises(tfrecord.TFRecordError) as info:
    list(tfrecord.iter_records(path))
  assert (info.value.field, info.value.index) == ('data_crc', 1)
  records = list(tfrecord.iter_records(path, yield_bad=True))
  assert [r.error is None for r in records] == [True, False, True]
  assert records[2].data == b'c' * 30
  # Without CRC checks the flipped byte goes through unnoticed.
  assert len(list(tfrecord.iter_records(path, check_crc=False))) == 3


def test_failed_write_keeps_existing_file(tmp_path):
  path = tmp_path / 'keep.tfrecord'
  tfrecord.write_records(path, [b'old'])
  before = path.read_bytes()

  def failing():
    yield b'new'
    raise RuntimeError('generator failed')

  with pytest.raises(RuntimeError):
    tfrecord.write_records(path, failing())
  assert path.read_bytes() == before
  assert os.listdir(tmp_path) == ['keep.tfrecord']  # no temp file left


def _indices_read(path):
  """The record indices `iter_records` reaches, bad ones included."""
  read = []
  try:
    for record in tfrecord.iter_records(path, yield_bad=True):
      read.append(record.index)
  except tfrecord.TFRecordError:
    pass
  return read


def test_count_records_counts_what_iteration_numbers(tmp_path):
  path = tmp_path / 'r.tfrecord'
  tfrecord.write_records(path, [b'a' * n for n in (1, 300, 0, 17)])
  whole = path.read_bytes()
  assert tfrecord.count_records(path) == len(_indices_read(path)) == 4
  cases = {
      'truncated data': whole[:-3],
      'truncated header': whole + b'\x01\x02',
      # The second record's data CRC: that record is still counted.
      'bad data crc': whole[:8 + 4 + 1 + 4 + 8 + 4 + 300 + 4 - 1] + b'\x00' +
                      whole[8 + 4 + 1 + 4 + 8 + 4 + 300 + 4:],
      # The second record's length CRC: it ends the file.
      'bad length crc': whole[:8 + 4 + 1 + 4 + 8] + b'\x00\x00\x00\x00' +
                        whole[8 + 4 + 1 + 4 + 12:],
      'empty': b''}
  for name, data in cases.items():
    path.write_bytes(data)
    assert tfrecord.count_records(path) == len(_indices_read(path)), name
