"""The evaluator's resumable output files.

A run writes its rows to `per_scenario.jsonl` (one process) or
`per_scenario.jsonl.process-<p>-of-<n>` (each of several processes), with
the run's fingerprint beside them (`run.json`, or the process's
`run.json.process-<p>-of-<n>`). A run of the same fingerprint finding rows
there (a killed run) continues after them; another run's rows are
replaced. With several processes, process 0 gathers every process's rows
into `per_scenario.jsonl` once all are written.
"""

from __future__ import annotations

import json
import pathlib

import ml_collections
from jax.experimental import multihost_utils

from cplanner_jax import methods
from cplanner_jax.data import reader

ROWS_FILE = 'per_scenario.jsonl'
RUN_FILE = 'run.json'
SUMMARY_FILE = 'summary.json'
TRAJECTORIES_DIR = 'trajectories'


def run_fingerprint(config: ml_collections.ConfigDict) -> dict:
  """What decides the rows: a run resumes only the rows of the same one,
  on the same files (records regenerated or a checkpoint retrained at the
  same path start the run afresh)."""
  fields = ('data', 'policy', 'sim', 'metrics', 'seed')
  out = {k: config[k].to_dict() if hasattr(config[k], 'to_dict') else
         config[k] for k in fields}
  out['data_files'] = reader.spec_stamps(config.data.path)
  checkpoint = config.policy.get('checkpoint', '')
  out['checkpoint_files'] = reader.file_stamps(sorted(
      pathlib.Path(checkpoint).rglob('*'))) if checkpoint else []
  return out


def _same_run(written: dict, fingerprint: dict) -> bool:
  """Whether a fingerprint read back is `fingerprint`'s run: the same
  fields, a policy alias counting as the method it names (a run written as
  'mlp_decoder' is the 'mlp' run)."""
  def canonical(fp):
    fp = json.loads(json.dumps(fp))
    policy = fp.get('policy')
    if isinstance(policy, dict) and 'name' in policy:
      policy['name'] = methods.ALIASES.get(policy['name'], policy['name'])
    return fp
  return canonical(written) == canonical(fingerprint)


def rows_name(process: int, processes: int) -> str:
  """The rows file a process writes (one process: the output itself)."""
  return (ROWS_FILE if processes == 1 else
          f'{ROWS_FILE}.process-{process}-of-{processes}')


def _run_name(rows_file: str) -> str:
  """The fingerprint file beside a rows file."""
  return RUN_FILE + rows_file[len(ROWS_FILE):]


def write_atomic(path: pathlib.Path, text: str) -> None:
  tmp = path.with_name(path.name + '.tmp')
  tmp.write_text(text)
  tmp.replace(path)


def resumable_rows(output_dir: pathlib.Path, fingerprint: dict,
                   rows_file: str = ROWS_FILE) -> list:
  """The complete rows a killed run of the same config left in
  `output_dir / rows_file` (a torn last line is dropped); [] for another
  run's."""
  rows_path = output_dir / rows_file
  run_path = output_dir / _run_name(rows_file)
  if not (rows_path.exists() and run_path.exists()):
    return []
  try:
    same = _same_run(json.loads(run_path.read_text()), fingerprint)
  except json.JSONDecodeError:
    return []
  if not same:
    return []
  rows = []
  for line in rows_path.read_text().splitlines():
    try:
      rows.append(json.loads(line))
    except json.JSONDecodeError:
      break  # the line a kill cut short, and nothing after it
  return rows


def open_rows(output_dir: pathlib.Path, fingerprint: dict, rows_file: str,
              append: bool):
  """`rows_file` for writing, with the run's fingerprint beside it; when
  resuming, rewritten to its complete rows first."""
  rows_path = output_dir / rows_file
  if append:
    rows = resumable_rows(output_dir, fingerprint, rows_file)
    rows_path.write_text(''.join(json.dumps(r) + '\n' for r in rows))
    return open(rows_path, 'a')
  (output_dir / _run_name(rows_file)).write_text(
      json.dumps(fingerprint, indent=2))
  return open(rows_path, 'w')


def gather(output_dir: pathlib.Path, fingerprint: dict, processes: int,
           process: int, failed: list) -> tuple[list, list]:
  """Once every process has written its rows: all rows in stream order and
  every process's skipped records; process 0 writes them as the run's
  `per_scenario.jsonl` (and `run.json`)."""
  errors = output_dir / f'{rows_name(process, processes)}.failed.json'
  write_atomic(errors, json.dumps(failed))
  multihost_utils.sync_global_devices('cplanner_evaluate_rows_written')
  rows, failed = [], []
  for p in range(processes):
    name = rows_name(p, processes)
    rows += resumable_rows(output_dir, fingerprint, name)
    failed += json.loads((output_dir / f'{name}.failed.json').read_text())
  rows.sort(key=lambda row: row['index'])
  if process == 0 and rows:
    write_atomic(output_dir / RUN_FILE, json.dumps(fingerprint, indent=2))
    write_atomic(output_dir / ROWS_FILE,
                 ''.join(json.dumps(r) + '\n' for r in rows))
  # Nobody starts another run in this directory before the gather is read.
  multihost_utils.sync_global_devices('cplanner_evaluate_rows_gathered')
  return rows, failed
