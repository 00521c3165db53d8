"""A generated scenario to draw and the size of a written PNG.

`tests/visualize` is a package (`from tests.visualize import
visualize_helpers`): its `test_tokens.py` shares its name with
tests/tokenize's."""

import functools
import pathlib
import struct

from cplanner_jax.data import datatypes
from cplanner_jax.scenarios import generate

PNG_SIGNATURE = b'\x89PNG\r\n\x1a\n'


@functools.cache
def scenario(family: str = 'cruise', index: int = 0) -> datatypes.Scenario:
  """One scenario of the embedded suite's training split (seed 0): about
  two seconds to build, so each test process builds it once."""
  return generate.generate_one(family, 'train', 0, index,
                               generate.load_config())[0]


def png_size(path: pathlib.Path) -> tuple[int, int]:
  """(width, height) in pixels from the PNG's header; asserts the file is a
  PNG (its signature and first chunk, IHDR)."""
  raw = pathlib.Path(path).read_bytes()
  assert raw[:8] == PNG_SIGNATURE, f'{path} is not a PNG'
  assert raw[12:16] == b'IHDR', f'{path}: no IHDR chunk first'
  return struct.unpack('>II', raw[16:24])
