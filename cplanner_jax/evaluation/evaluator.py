"""The evaluator: a policy in closed loop over scenarios, scored per episode.

`Evaluator` is the one sequence every caller runs (the command line, the
trainer's validation, `demo`, the reproduction runner, the benchmarks):
key each scenario by its stream index, tokenize for a learned policy, run
the jitted rollout (`rollout.make_batch_rollout`), turn its output into
rows and summarise them. `evaluate(config)` runs it over a config's
scenario stream and writes the outputs to `config.output_dir`:
  * `per_scenario.jsonl`: one row per scenario (episode flags, progress,
    AR@x, intention, and the SDC's per-frame metrics for frames 10..90);
  * `summary.json`: OR, CR, PR, mAR (%) over all episodes and as the mean
    over intention classes, with counts;
  * `trajectories/<scenario_id>.npz` with `save_trajectories`.
A record that fails to load is reported and skipped.

Several processes (`jax.distributed`, joined through
`cli.initialize_distributed`) split the spec file by file: each reads its
own shards, evaluates them on its local devices and writes its rows to
`per_scenario.jsonl.process-<p>-of-<n>`. Once every process is done,
process 0 gathers those rows into `per_scenario.jsonl`, in the order one
process would have written them, and writes `summary.json`
(`outputs.py`). A scenario's random stream is keyed by its record's
position in the spec, so the rows are the same whatever the number of
processes or devices.
"""

from __future__ import annotations

import itertools
import json
import pathlib
import time
from typing import Any, Callable, Iterable, Iterator

import jax
import ml_collections
import numpy as np

from cplanner_jax import methods
from cplanner_jax import sharding
from cplanner_jax import tokenize
from cplanner_jax.data import datatypes
from cplanner_jax.data import reader
from cplanner_jax.evaluation import outputs
from cplanner_jax.evaluation import policies
from cplanner_jax.evaluation import rollout as rollout_lib
from cplanner_jax.evaluation import summary as summary_lib
from cplanner_jax.sim import dynamics as dynamics_lib
from cplanner_jax.sim import waymax_adapter
from cplanner_jax.sim.config import SimConfig, sim_config_from
from cplanner_jax.sim.metrics import episode
from cplanner_jax.tokenize.config import TokenizerConfig


class NoScenariosError(ValueError):
  """The evaluation read no scenario: there is nothing to report."""


class Evaluator:
  """A policy in the closed loop of `sim_config`, scored as the protocol
  scores the SDC.

  Attributes:
    sim_config: the simulator's settings.
    thresholds: the arrival thresholds of AR@x.
    label: the rows' `policy` field.
    rollout: the jitted `make_batch_rollout` (compiled once per batch
      shape).
  """

  def __init__(self, sim_config: SimConfig, policy: Callable, *,
               tokenizer: TokenizerConfig | None = None,
               exact_offroad: bool = True,
               thresholds=episode.ARRIVAL_THRESHOLDS,
               chunk_size: int = 4, seed: int = 0, label: str = '',
               mesh: jax.sharding.Mesh | None = None,
               save_plans: bool = False):
    """See `rollout.make_batch_rollout` for the arguments it takes; `seed`
    keys every scenario's random stream, `mesh` (None: the batch as given,
    on the default device) splits each batch over its devices."""
    if int(chunk_size) < 1:
      raise ValueError(f'config.chunk_size={chunk_size}: expected >= 1')
    self.sim_config = sim_config
    self.tokenizer = tokenizer
    self.thresholds = tuple(thresholds)
    self.label = label
    self.mesh = mesh
    self.seed_key = jax.random.PRNGKey(int(seed))
    self.rollout = rollout_lib.make_batch_rollout(
        sim_config, policy, exact_offroad, self.thresholds, int(chunk_size),
        tokenizer=tokenizer, mesh=mesh, save_plans=save_plans)

  @classmethod
  def from_config(cls, config: ml_collections.ConfigDict, policy: Callable,
                  *, sim_config: SimConfig, **kwargs) -> 'Evaluator':
    """From a config's `metrics`, `chunk_size` and `seed` fields
    (`configs/evaluate.py`'s, or a training config's `validation`) and its
    `sim` section as the entry point converted it (`sim_config`, once:
    the entry point reads it before the evaluator exists, for the policy's
    dynamics); `kwargs` go to the constructor (and override
    `chunk_size`)."""
    kwargs.setdefault('chunk_size', int(config.chunk_size))
    return cls(sim_config, policy,
               exact_offroad=bool(config.metrics.exact_offroad),
               thresholds=tuple(config.metrics.arrival_thresholds),
               seed=int(config.seed), **kwargs)

  def run(self, batch: datatypes.Scenario, indices, params: Any = None,
          statics: Any = None) -> dict:
    """The rollout's output (host arrays) on `batch [B]`, scenario i keyed
    by its stream index `indices[i]`; a learned policy's `statics [B]` are
    built here unless given."""
    keys = rollout_lib.index_keys(self.seed_key, indices)
    if self.tokenizer is not None and statics is None:
      statics = tokenize.build_static_batch(batch, self.tokenizer)
    if self.mesh is not None:
      batch, keys = sharding.shard_batch((batch, keys), self.mesh)
      if statics is not None:
        statics = sharding.shard_batch(statics, self.mesh)
    return jax.device_get(self.rollout(batch, keys, params, statics))

  def rows(self, batch: datatypes.Scenario, out: dict, real: int,
           indices=None) -> list[dict]:
    """The rows of the first `real` scenarios of `batch` from `run`'s
    output, each with its stream `index` when `indices` are given."""
    rows = rollout_lib.batch_rows(batch, out, real, self.label,
                                  self.sim_config, self.thresholds)
    if indices is not None:
      for row, index in zip(rows, indices):
        row['index'] = int(index)
    return rows

  def summarize(self, rows: list[dict]) -> dict:
    return summary_lib.summarize(rows, self.thresholds)

  def evaluate_batch(self, batch: datatypes.Scenario, params: Any = None,
                     statics: Any = None) -> dict:
    """The summary of one batch `[B]` whose scenarios are the stream's
    first B (indices 0..B-1)."""
    size = batch.batch_shape[0]
    out = self.run(batch, np.arange(size), params, statics)
    return self.summarize(self.rows(batch, out, size))

  @property
  def num_compiles(self) -> int | None:
    size = getattr(self.rollout, '_cache_size', None)
    return size() if callable(size) else None


def _batches(indexed: Iterable[tuple[int, datatypes.Scenario]],
             batch_size: int
             ) -> Iterator[tuple[datatypes.Scenario, np.ndarray, int]]:
  """Fixed-size batches of `(stream index, scenario)`; the last is padded by
  repeating its last scenario, so the jitted rollout compiles once.

  Yields (batch `[batch_size, ...]`, stream indices `[batch_size]`, number
  of real scenarios in it).
  """
  chunk = []
  for item in indexed:
    chunk.append(item)
    if len(chunk) == batch_size:
      yield (datatypes.stack_scenarios([s for _, s in chunk]),
             np.array([i for i, _ in chunk]), batch_size)
      chunk = []
  if chunk:
    real = len(chunk)
    chunk += [chunk[-1]] * (batch_size - real)
    yield (datatypes.stack_scenarios([s for _, s in chunk]),
           np.array([i for i, _ in chunk]), real)


def evaluate(config: ml_collections.ConfigDict,
             scenarios: Iterable[datatypes.Scenario] | None = None,
             policy: Callable | None = None) -> dict:
  """Runs the evaluation of `config`; returns the summary dict.

  Args:
    config: see `configs/evaluate.py`.
    scenarios: evaluate these instead of reading `config.data.path` (tests).
    policy: a `policy(params, observation, rng) -> Action` (observation: the
      simulator state) to evaluate instead of `config.policy.name`'s; it is
      labelled `config.policy.label`.

  Raises:
    NoScenariosError: nothing was read; earlier outputs are left as they are.
    ValueError: a field out of range (naming it).
    FileNotFoundError, policies.CheckpointError: see
      `policies.load_learned_policy`.
  """
  sim_config = sim_config_from(config.sim.to_dict())
  if sim_config.backend == 'waymax':  # fail before reading any data
    waymax_adapter.check_supported(sim_config)
    waymax_adapter.import_waymax()
  if policy is None:
    name = methods.canonical_name(config.policy.name)
    loaded = policies.load_policy(
        config.policy, dynamics_lib.get_dynamics(sim_config.dynamics))
  else:
    name = config.policy.name
    loaded = policies.LoadedPolicy(policy=policy)
  thresholds = tuple(config.metrics.arrival_thresholds)
  batch_size = int(config.batch_size)
  if batch_size < 1:
    raise ValueError(f'config.batch_size={batch_size}: expected >= 1')
  if int(config.chunk_size) < 1:
    raise ValueError(f'config.chunk_size={config.chunk_size}: expected >= 1')
  output_dir = pathlib.Path(config.output_dir)
  output_dir.mkdir(parents=True, exist_ok=True)
  if config.save_trajectories:
    (output_dir / outputs.TRAJECTORIES_DIR).mkdir(exist_ok=True)

  mesh = sharding.make_mesh(jax.local_devices())
  # Every device gets the same number of scenarios per batch.
  batch_size = -(-batch_size // mesh.size) * mesh.size
  process, processes = jax.process_index(), jax.process_count()
  stats = reader.ReadStats()
  read_path = None
  if scenarios is None:
    read_path = config.data.path
    padding = datatypes.PaddingConfig.from_section(config.data)
    indexed = reader.read_indexed_scenarios(
        config.data.path, part=process, num_parts=processes,
        padding=padding, record_format=config.data.record_format,
        skip_bad=True, stats=stats)
  else:
    indexed = ((i, s) for i, s in enumerate(scenarios)
               if i % processes == process)
  if config.data.max_scenarios >= 0:
    # Indices rise along each process's stream.
    indexed = itertools.takewhile(
        lambda item: item[0] < config.data.max_scenarios, indexed)
  fingerprint = outputs.run_fingerprint(config)
  rows_file = outputs.rows_name(process, processes)
  rows = (outputs.resumable_rows(output_dir, fingerprint, rows_file)
          if config.resume else [])
  if rows:
    print(f'evaluate: resuming {output_dir / rows_file} after {len(rows)} '
          'scenarios already written')
    indexed = itertools.islice(indexed, len(rows), None)

  label = config.policy.label or name
  evaluator = Evaluator.from_config(
      config, loaded.policy, sim_config=sim_config,
      tokenizer=loaded.tokenizer, label=label,
      chunk_size=min(int(config.chunk_size), batch_size // mesh.size),
      mesh=mesh, save_plans=bool(config.save_trajectories))
  params = (None if loaded.params is None else
            sharding.replicate(loaded.params, mesh))
  bar = _progress_bar(config.progress_bar)
  started = time.perf_counter()
  first_batch_seconds = None
  num_errors_reported = 0
  num_resumed = len(rows)
  jsonl = None  # opened with the first result: a run that reads nothing
  # leaves an earlier run's outputs as they were.
  try:
    for batch, indices, real in _batches(indexed, batch_size):
      datatypes.check_scenario(batch)
      t0 = time.perf_counter()
      out = evaluator.run(batch, indices, params)
      if first_batch_seconds is None:
        first_batch_seconds = time.perf_counter() - t0
        jsonl = outputs.open_rows(output_dir, fingerprint, rows_file,
                                  append=bool(rows))
      for i, row in enumerate(evaluator.rows(batch, out, real, indices)):
        rows.append(row)
        jsonl.write(json.dumps(row) + '\n')
        if config.save_trajectories:
          _save_trajectory(output_dir, row['scenario_id'], out, i)
      # A killed run keeps every finished batch's rows.
      jsonl.flush()
      for error in stats.errors[num_errors_reported:]:
        print(f'skipped a scenario that failed to load: {error}')
      num_errors_reported = len(stats.errors)
      bar.update(real)
  finally:
    if jsonl is not None:
      jsonl.close()
  bar.close()
  for error in stats.errors[num_errors_reported:]:
    print(f'skipped a scenario that failed to load: {error}')
  failed = [str(e) for e in stats.errors]
  if processes > 1:
    rows, failed = outputs.gather(output_dir, fingerprint, processes,
                                  process, failed)
  if not rows:
    source = ('the scenarios passed to evaluate()' if read_path is None else
              f'config.data.path={read_path!r}')
    raise NoScenariosError(
        f'no scenario was read from {source} ({stats.num_skipped} record(s) '
        'failed to load); nothing was evaluated and no output was written')
  elapsed = time.perf_counter() - started

  summary = evaluator.summarize(rows)
  summary.update({
      'policy': name, 'agents': sim_config.agents,
      'dynamics': sim_config.dynamics, 'backend': sim_config.backend,
      'environment': sim_config.environment,
      'invalidate_on_end': sim_config.removes_agents_at_route_end,
      'new_objects_enter': sim_config.new_objects_enter,
      'num_scenarios': len(rows), 'num_failed': len(failed),
      'failed': failed,
      'seconds': elapsed, 'first_batch_seconds': first_batch_seconds,
      'batch_size': batch_size, 'num_devices': jax.device_count(),
      'num_processes': processes,
      'num_resumed': num_resumed,
      # One compile for the whole run: every batch has the same shape.
      'num_compiles': evaluator.num_compiles,
  })
  if process == 0:
    with open(output_dir / outputs.SUMMARY_FILE, 'w') as f:
      json.dump(summary, f, indent=2)
  print(summary_lib.format_table([
      (f'{label} ({sim_config.agents}) all', summary['all']),
      (f'{label} ({sim_config.agents}) intent.', summary['intention_mean'])]))
  return summary


def _save_trajectory(output_dir: pathlib.Path, scenario_id: str, out: dict,
                     i: int) -> None:
  """Scenario `i`'s simulated trajectory and, for a planner, its per-step
  plans (ego frame of each step), for `python -m cplanner_jax.visualize`."""
  arrays = {f: out['trajectory'][f][i] for f in rollout_lib.TRAJECTORY_FIELDS}
  arrays.update({f'plans_{k}': v[i] for k, v in out.get('plans', {}).items()})
  np.savez(output_dir / outputs.TRAJECTORIES_DIR / f'{scenario_id}.npz',
           **arrays)


class _NoBar:

  def update(self, n):
    del n

  def close(self):
    pass


def _progress_bar(enabled: bool):
  if not enabled:
    return _NoBar()
  import tqdm  # pylint: disable=g-import-not-at-top
  return tqdm.tqdm(unit='scenario', desc='evaluate')
