"""What every benchmark does with its numbers once it has printed them."""

from __future__ import annotations

import json
import pathlib
from typing import Any


def write_results(path, payload: Any) -> pathlib.Path:
  """Writes `payload` as indented JSON to `path` (folders made as needed;
  values JSON cannot hold are written as their `str`) and says where."""
  path = pathlib.Path(path)
  path.parent.mkdir(parents=True, exist_ok=True)
  path.write_text(json.dumps(payload, indent=2, default=str) + '\n')
  print(f'wrote {path}')
  return path
