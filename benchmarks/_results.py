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


def read_jsonl(path) -> list[tuple[int, Any]]:
  """(line number, value) of every non-blank line of a JSON-lines file; a
  line that is not JSON stops with the file and line."""
  path = pathlib.Path(path)
  rows = []
  for number, line in enumerate(path.read_text().splitlines(), 1):
    if not line.strip():
      continue
    try:
      rows.append((number, json.loads(line)))
    except json.JSONDecodeError as e:
      raise SystemExit(f'{path}:{number}: not JSON ({e})') from e
  return rows
