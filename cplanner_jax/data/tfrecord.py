"""TFRecord framing without TensorFlow.

Each record on disk is

  uint64 length (little endian)
  uint32 masked CRC-32C of the 8 length bytes
  `length` bytes of data
  uint32 masked CRC-32C of the data

where `masked(crc) = ((crc >> 15) | (crc << 17)) + 0xa282ead8 (mod 2**32)`.
Readers check both CRCs; a short read or a CRC mismatch raises
`TFRecordError` naming the file and the record index.
"""

from __future__ import annotations

import dataclasses
import os
import struct
from typing import BinaryIO, Iterable, Iterator

import google_crc32c

from cplanner_jax.data.errors import ScenarioReadError

_MASK_DELTA = 0xA282EAD8
_LENGTH = struct.Struct('<Q')
_CRC = struct.Struct('<I')
_HEADER_BYTES = _LENGTH.size + _CRC.size


class TFRecordError(ScenarioReadError):
  """Broken framing: truncated record or CRC mismatch (always located)."""

  def __init__(self, path: str, index: int, field: str, detail: str):
    super().__init__(field, detail, path=str(path), index=index)

  def located(self, path: str, index: int) -> 'TFRecordError':
    return TFRecordError(path, index, self.field, self.detail)


def masked_crc32c(data: bytes) -> int:
  crc = google_crc32c.value(data)
  return (((crc >> 15) | (crc << 17)) + _MASK_DELTA) & 0xFFFFFFFF


@dataclasses.dataclass(frozen=True)
class Record:
  """One raw record and where it came from."""

  path: str
  index: int
  data: bytes
  # Set instead of raising when `iter_records(..., yield_bad=True)` meets a
  # record whose data fails its CRC (the framing itself is intact).
  error: TFRecordError | None = None


def _read_exact(stream: BinaryIO, size: int) -> bytes:
  chunk = stream.read(size)
  # Regular files return everything at once; loop for pipes and sockets.
  while len(chunk) < size:
    more = stream.read(size - len(chunk))
    if not more:
      break
    chunk += more
  return chunk


def iter_records(path: str | os.PathLike, check_crc: bool = True,
                 yield_bad: bool = False) -> Iterator[Record]:
  """Streams the records of one TFRecord file.

  With `yield_bad`, a record whose data fails its CRC is yielded with
  `error` set and reading goes on with the next record; a broken length
  still ends the file with an error, as nothing after it can be located.

  Raises:
    TFRecordError: (a `ScenarioReadError`) a truncated header or data, or
      a CRC mismatch. Records before the bad one have been yielded.
  """
  path = os.fspath(path)
  with open(path, 'rb') as stream:
    index = 0
    while True:
      header = _read_exact(stream, _HEADER_BYTES)
      if not header:
        return
      if len(header) < _HEADER_BYTES:
        raise TFRecordError(path, index, 'length', (
            f'truncated record header ({len(header)} of {_HEADER_BYTES} '
            'bytes)'))
      length_bytes = header[:_LENGTH.size]
      (length,) = _LENGTH.unpack(length_bytes)
      (length_crc,) = _CRC.unpack_from(header, _LENGTH.size)
      if check_crc and masked_crc32c(length_bytes) != length_crc:
        raise TFRecordError(path, index, 'length_crc',
                            'bad CRC-32C of the record length')
      data = _read_exact(stream, length)
      footer = _read_exact(stream, _CRC.size)
      if len(data) < length or len(footer) < _CRC.size:
        raise TFRecordError(path, index, 'data', (
            f'truncated record: expected {length} data bytes + 4 CRC bytes, '
            f'file ends after {len(data) + len(footer)}'))
      if check_crc and masked_crc32c(data) != _CRC.unpack(footer)[0]:
        error = TFRecordError(path, index, 'data_crc',
                              'bad CRC-32C of the record data')
        if not yield_bad:
          raise error
        yield Record(path, index, data, error)
      else:
        yield Record(path, index, data)
      index += 1


def count_records(path: str | os.PathLike) -> int:
  """The records `iter_records(path)` would number (0, 1, ...), found by
  seeking past each record's data: those before a broken length field or a
  truncated record count, as they would be read; nothing after one does."""
  path = os.fspath(path)
  size = os.path.getsize(path)
  count, offset = 0, 0
  with open(path, 'rb') as stream:
    while True:
      stream.seek(offset)
      header = _read_exact(stream, _HEADER_BYTES)
      if len(header) < _HEADER_BYTES:
        return count
      length_bytes = header[:_LENGTH.size]
      (length,) = _LENGTH.unpack(length_bytes)
      (length_crc,) = _CRC.unpack_from(header, _LENGTH.size)
      if masked_crc32c(length_bytes) != length_crc:
        return count
      offset += _HEADER_BYTES + length + _CRC.size
      if offset > size:
        return count
      count += 1


def encode_record(data: bytes) -> bytes:
  """The framed bytes of one record."""
  length_bytes = _LENGTH.pack(len(data))
  return b''.join((length_bytes, _CRC.pack(masked_crc32c(length_bytes)), data,
                   _CRC.pack(masked_crc32c(data))))


def write_records(path: str | os.PathLike, records: Iterable[bytes]) -> int:
  """Writes `records` to `path` atomically; returns how many were written.

  The records go to a temporary file beside `path` that replaces `path` only
  after the last one is written, so an error (in the caller's iterator too)
  leaves any existing file at `path` untouched.
  """
  path = os.fspath(path)
  directory = os.path.dirname(os.path.abspath(path))
  tmp_path = os.path.join(directory,
                          f'.{os.path.basename(path)}.tmp-{os.getpid()}')
  count = 0
  try:
    with open(tmp_path, 'wb') as stream:
      for data in records:
        stream.write(encode_record(data))
        count += 1
      stream.flush()
      os.fsync(stream.fileno())
    os.replace(tmp_path, path)
  except BaseException:
    if os.path.exists(tmp_path):
      os.remove(tmp_path)
    raise
  return count
