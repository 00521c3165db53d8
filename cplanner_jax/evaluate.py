"""Batch closed-loop evaluator: OR, CR, PR and arrival rates per scenario.

    python -m cplanner_jax.evaluate --config configs/evaluate.py

Streams scenarios from `config.data.path` (any `read_scenarios` spec),
batches them to a fixed shape (the last batch padded by repeating a
scenario, so the jitted rollout compiles once), runs the vmapped rollouts
and writes to `config.output_dir`:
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
process would have written them, and writes `summary.json`. A scenario's
random stream is keyed by its record's position in the spec, so the rows
are the same whatever the number of processes or devices.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import pathlib
import time
from typing import Any, Callable, Iterable, Iterator

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from jax.sharding import PartitionSpec

from cplanner_jax import cli
from cplanner_jax import planning
from cplanner_jax import sharding
from cplanner_jax import tokenize
from jax.experimental import multihost_utils

from cplanner_jax.data import datatypes
from cplanner_jax.data import reader
from cplanner_jax.planning import checkpoint
from cplanner_jax.sim import dynamics as dynamics_lib
from cplanner_jax.sim import env
from cplanner_jax.sim import metrics as metrics_lib
from cplanner_jax.sim import waymax_adapter
from cplanner_jax.sim.agents import expert
from cplanner_jax.sim.config import SimConfig, sim_config_from
from cplanner_jax.sim.metrics import episode
from cplanner_jax.tokenize.config import TokenizerConfig

POLICIES = ('expert', 'constant_velocity', 'plant', 'mlp_decoder',
            'diffusion', 'consistency')
# The planner kind each learned policy name needs in its checkpoint.
LEARNED_KINDS = {'plant': 'plant', 'mlp_decoder': 'mlp',
                 'diffusion': 'diffusion', 'consistency': 'consistency'}
STEP_METRICS = metrics_lib.PROTOCOL_METRICS
TRAJECTORY_FIELDS = ('x', 'y', 'yaw', 'vel_x', 'vel_y', 'valid')


class NoScenariosError(ValueError):
  """The evaluation read no scenario: there is nothing to report."""


class CheckpointError(ValueError):
  """`config.policy.checkpoint` is missing or holds another planner kind."""


def scenario_keys(seed_key: jax.Array, first_index: int, count: int
                  ) -> jax.Array:
  """The PRNG keys of scenarios `first_index .. first_index + count - 1`.

  Each is `fold_in(seed_key, index)` of the scenario's position in the
  evaluated stream, so a scenario's random stream (and a stochastic
  planner's result) does not depend on the batch size, the chunk size or the
  device count.
  """
  return index_keys(seed_key, np.arange(first_index, first_index + count))


def index_keys(seed_key: jax.Array, indices) -> jax.Array:
  """`fold_in(seed_key, index)` for each of `indices` `[B]`."""
  indices = jnp.asarray(indices, dtype=jnp.uint32)
  return jax.vmap(jax.random.fold_in, (None, 0))(seed_key, indices)


def make_policy(name: str, dynamics: dynamics_lib.DynamicsModel) -> Callable:
  """The reference ego policies `policy(params, observation, rng) -> Action`
  (observation: the simulator state)."""
  if name == 'expert':
    return expert.make_expert_policy(dynamics)
  if name == 'constant_velocity':
    return expert.make_constant_velocity_policy(dynamics)
  raise ValueError(f'config.policy.name={name!r}: expected one of {POLICIES}')


@dataclasses.dataclass
class LearnedPolicy:
  """A trained planner as the evaluator's policy.

  Attributes:
    policy: `policy(params, observation, rng) -> Action` on tokens.
    params: its EMA weights.
    tokenizer: the layout it was trained on (observations are built from
      it).
  """

  policy: Callable
  params: Any
  tokenizer: TokenizerConfig


def load_learned_policy(policy_config: ml_collections.ConfigDict
                        ) -> LearnedPolicy:
  """`config.policy` of a learned planner: its checkpoint and sampler.

  Raises:
    FileNotFoundError, ValueError: a missing checkpoint or one of another
      kind, naming the path and `config.policy.checkpoint`.
  """
  name = policy_config.name
  path = policy_config.checkpoint
  if not path:
    raise CheckpointError(f'config.policy.name={name!r} needs '
                     'config.policy.checkpoint (a training workdir)')
  planner, params, train_config = checkpoint.load_planner(
      path, 'config.policy.checkpoint')
  if planner.kind != LEARNED_KINDS[name]:
    raise CheckpointError(
        f'config.policy.checkpoint={path!r} holds a {planner.kind!r} planner'
        f', but config.policy.name={name!r} needs a '
        f'{LEARNED_KINDS[name]!r} one')
  steps = policy_config.steps
  if steps is None:
    steps = 10 if name == 'diffusion' else 1
  sampler = planning.PolicyConfig(
      steps=int(steps), num_candidates=int(policy_config.num_candidates))
  generative_config = checkpoint.generative_config(train_config)
  return LearnedPolicy(
      policy=planning.make_policy(planner, generative_config, sampler),
      params=params,
      tokenizer=TokenizerConfig.from_config(train_config.tokenizer))


def make_batch_rollout(sim_config: SimConfig, policy: Callable,
                       exact_offroad: bool = True,
                       thresholds=episode.ARRIVAL_THRESHOLDS,
                       chunk_size: int = 4,
                       tokenizer: TokenizerConfig | None = None,
                       mesh: jax.sharding.Mesh | None = None,
                       save_plans: bool = False) -> Callable:
  """Jitted `fn(scenarios [B], rngs [B], params=None, statics=None) -> dict`
  of per-scenario results.

  The output holds the SDC's per-step metrics (`[B, S + 1]` value / valid,
  computed for the SDC alone; `exact_offroad`: its off-road by the exact
  brute-force search, else by the grid index), the episode aggregates and
  the final simulated trajectory. Scenarios are
  vmapped `chunk_size` at a time and the chunks run one after the other
  (`lax.map`), which keeps a step's working set in cache: on 2 CPU cores
  chunks of 4 beat one vmap over 64 by several times.

  With `tokenizer`, the policy observes the tokenizer's output built from
  `statics [B]` (`tokenize.build_static_batch`), the learned planners'
  observation; without, it observes the simulator state. `params` is the
  policy's first argument (a planner's weights: a new checkpoint reuses the
  compiled program). With `save_plans`, the output's 'plans' holds what the
  policy reported beside each action (`Action.info`, time after batch: a
  planner's candidate and executed plans, `planning.choose_action`).

  With a `mesh` of several devices, the batch (a multiple of `mesh.size`,
  laid out by `sharding.shard_batch`) is split over its 'data' axis and
  each device runs its own scenarios' chunks (`shard_map`); the
  parameters are replicated. A scenario's result does not depend on the
  device count.
  """

  def one(scenario, rng, params, static):
    metrics_fn = metrics_lib.make_sdc_metrics_fn(scenario, STEP_METRICS,
                                                 exact_offroad)
    observation_fn = (None if tokenizer is None else
                      tokenize.make_observation_fn(static, tokenizer))
    if sim_config.backend == 'waymax':
      out = waymax_adapter.rollout(scenario, policy=policy, params=params,
                                   rng=rng, config=sim_config,
                                   metrics_fn=metrics_fn,
                                   observation_fn=observation_fn)
    else:
      out = env.rollout(env.reset(scenario, sim_config), policy=policy,
                        params=params, rng=rng, config=sim_config,
                        metrics_fn=metrics_fn, observation_fn=observation_fn)
    sdc_metrics = out.metrics  # {name: [S + 1]}
    summary = episode.summarize_episode(sdc_metrics, thresholds)
    traj = out.final_state.sim_trajectory
    result = {
        'steps': sdc_metrics,
        'episode': summary,
        'trajectory': {f: getattr(traj, f) for f in TRAJECTORY_FIELDS},
    }
    if save_plans and out.ego_actions.info is not None:
      result['plans'] = out.ego_actions.info
    return result

  def run(scenarios, rngs, params=None, statics=None):
    if tokenizer is not None and statics is None:
      raise ValueError('make_batch_rollout(tokenizer=...) needs the '
                       "scenarios' statics (tokenize.build_static_batch)")
    return jax.lax.map(lambda args: one(args[0], args[1], params, args[2]),
                       (scenarios, rngs, statics), batch_size=chunk_size)

  if mesh is None or mesh.size == 1:
    return jax.jit(run)
  data = PartitionSpec(sharding.DATA_AXIS)

  def sharded(scenarios, rngs, params=None, statics=None):
    # Each device maps over its own slice; a scan over a sharded batch
    # axis would otherwise gather it onto every device.
    return jax.shard_map(run, mesh=mesh,
                         in_specs=(data, data, PartitionSpec(), data),
                         out_specs=data, check_vma=False)(
                             scenarios, rngs, params, statics)

  return jax.jit(sharded)


def _batches(indexed: Iterable[tuple[int, datatypes.Scenario]],
             batch_size: int
             ) -> Iterator[tuple[datatypes.Scenario, np.ndarray, int]]:
  """Fixed-size batches of `(stream index, scenario)`; the last is padded by
  repeating its last scenario.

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


def _step_row(result: metrics_lib.MetricResult) -> list:
  value = np.asarray(result.value, np.float64)
  valid = np.asarray(result.valid)
  return [round(float(v), 4) if ok else None for v, ok in zip(value, valid)]


def format_table(rows: list[tuple[str, dict]]) -> str:
  """A table shaped like the paper's (`docs/PAPER.md`), all numbers in %."""
  width = max([24] + [len(name) for name, _ in rows])
  head = (f'| {"method":<{width}} | {"episodes":>8} | {"OR":>6} | '
          f'{"CR":>6} | {"PR":>6} | {"mAR":>6} |')
  lines = [head, '|' + '|'.join('-' * (len(c)) for c in head.split('|')[1:-1])
           + '|']
  for name, agg in rows:
    if not agg['count']:
      continue
    lines.append(f'| {name:<{width}} | {agg["count"]:>8} | '
                 f'{agg["OR"]:>6.2f} | '
                 f'{agg["CR"]:>6.2f} | {agg["PR"]:>6.2f} | '
                 f'{agg["mAR"]:>6.2f} |')
  return '\n'.join(lines)


def _aggregate(rows: list[dict], thresholds) -> dict:
  """Means in % over episodes (None without episodes)."""
  mean = lambda key: (100.0 * float(np.mean([r[key] for r in rows]))
                      if rows else None)
  out = {'count': len(rows), 'OR': mean('off_road'),
         'CR': mean('collision'), 'PR': mean('progress'),
         'mAR': mean('mAR'),
         # Episodes with a collision or an off-road event.
         'failure': (100.0 * float(np.mean([r['off_road'] or r['collision']
                                           for r in rows])) if rows else
                     None)}
  for x in thresholds:
    out[f'AR@{x}'] = mean(f'ar_{x}')
  return out


def summarize(rows: list[dict], thresholds=episode.ARRIVAL_THRESHOLDS
              ) -> dict:
  """`summary.json` content from the per-scenario rows."""
  overall = _aggregate(rows, thresholds)
  by_class = {name: _aggregate([r for r in rows if r['intention'] == name],
                               thresholds)
              for name in episode.INTENTIONS}
  present = [agg for agg in by_class.values() if agg['count']]
  keys = ['OR', 'CR', 'PR', 'mAR', 'failure'] + [f'AR@{x}'
                                                  for x in thresholds]
  class_mean = {k: (float(np.mean([a[k] for a in present])) if present
                    else None) for k in keys}
  class_mean['count'] = len(rows)
  class_mean['num_classes'] = len(present)
  return {'all': overall, 'intention_mean': class_mean,
          'per_intention': by_class}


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
  """
  sim_config = sim_config_from(config.sim.to_dict())
  if sim_config.backend == 'waymax':  # fail before reading any data
    waymax_adapter.check_supported(sim_config)
    waymax_adapter.import_waymax()
  dynamics = dynamics_lib.get_dynamics(sim_config.dynamics)
  learned = None
  if policy is None:
    if config.policy.name in LEARNED_KINDS:
      learned = load_learned_policy(config.policy)
      policy = learned.policy
    else:
      policy = make_policy(config.policy.name, dynamics)
  thresholds = tuple(config.metrics.arrival_thresholds)
  batch_size = int(config.batch_size)
  if batch_size < 1:
    raise ValueError(f'config.batch_size={batch_size}: expected >= 1')
  if int(config.chunk_size) < 1:
    raise ValueError(f'config.chunk_size={config.chunk_size}: expected >= 1')
  output_dir = pathlib.Path(config.output_dir)
  output_dir.mkdir(parents=True, exist_ok=True)
  if config.save_trajectories:
    (output_dir / 'trajectories').mkdir(exist_ok=True)

  mesh = sharding.make_mesh(jax.local_devices())
  # Every device gets the same number of scenarios per batch.
  batch_size = -(-batch_size // mesh.size) * mesh.size
  process, processes = jax.process_index(), jax.process_count()
  stats = reader.ReadStats()
  read_path = None
  if scenarios is None:
    read_path = config.data.path
    padding = datatypes.PaddingConfig(
        max_num_objects=config.data.max_num_objects,
        max_num_roadgraph_points=config.data.max_num_roadgraph_points)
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
  fingerprint = run_fingerprint(config)
  rows_name = _rows_name(process, processes)
  rows = (resumable_rows(output_dir, fingerprint, rows_name)
          if config.resume else [])
  if rows:
    print(f'evaluate: resuming {output_dir / rows_name} after {len(rows)} '
          'scenarios already written')
    indexed = itertools.islice(indexed, len(rows), None)

  run = make_batch_rollout(sim_config, policy, config.metrics.exact_offroad,
                           thresholds, min(config.chunk_size,
                                           batch_size // mesh.size),
                           tokenizer=None if learned is None else
                           learned.tokenizer, mesh=mesh,
                           save_plans=bool(config.save_trajectories))
  label = config.policy.label or config.policy.name
  seed_key = jax.random.PRNGKey(config.seed)
  params = None if learned is None else sharding.replicate(learned.params,
                                                           mesh)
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
      keys = index_keys(seed_key, indices)
      statics = (None if learned is None else
                 tokenize.build_static_batch(batch, learned.tokenizer))
      out = jax.device_get(run(*sharding.shard_batch(
          (batch, keys), mesh), params,
          None if statics is None else sharding.shard_batch(statics, mesh)))
      if first_batch_seconds is None:
        first_batch_seconds = time.perf_counter() - t0
        jsonl = _open_rows(output_dir, fingerprint, rows_name,
                           append=bool(rows))
      for i, row in enumerate(batch_rows(batch, out, real, label,
                                         sim_config, thresholds)):
        row['index'] = int(indices[i])
        rows.append(row)
        jsonl.write(json.dumps(row) + '\n')
        if config.save_trajectories:
          arrays = {f: out['trajectory'][f][i] for f in TRAJECTORY_FIELDS}
          # A planner's per-step plans (ego frame of each step), for
          # `python -m cplanner_jax.visualize`.
          arrays.update({f'plans_{k}': v[i] for k, v in
                         out.get('plans', {}).items()})
          np.savez(output_dir / 'trajectories' / f'{row["scenario_id"]}.npz',
                   **arrays)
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
    rows, failed = _gather(output_dir, fingerprint, processes, process,
                           failed)
  if not rows:
    source = ('the scenarios passed to evaluate()' if read_path is None else
              f'config.data.path={read_path!r}')
    raise NoScenariosError(
        f'no scenario was read from {source} ({stats.num_skipped} record(s) '
        'failed to load); nothing was evaluated and no output was written')
  elapsed = time.perf_counter() - started

  summary = summarize(rows, thresholds)
  summary.update({
      'policy': config.policy.name, 'agents': sim_config.agents,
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
      'num_compiles': _cache_size(run),
  })
  if process == 0:
    with open(output_dir / 'summary.json', 'w') as f:
      json.dump(summary, f, indent=2)
  print(format_table([(f'{label} ({sim_config.agents}) all', summary['all']),
                (f'{label} ({sim_config.agents}) intent.',
                 summary['intention_mean'])]))
  return summary


ROWS_FILE = 'per_scenario.jsonl'
RUN_FILE = 'run.json'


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


def _rows_name(process: int, processes: int) -> str:
  """The rows file a process writes (one process: the output itself)."""
  return (ROWS_FILE if processes == 1 else
          f'{ROWS_FILE}.process-{process}-of-{processes}')


def _gather(output_dir: pathlib.Path, fingerprint: dict, processes: int,
            process: int, failed: list) -> tuple[list, list]:
  """Once every process has written its rows: all rows in stream order and
  every process's skipped records; process 0 writes them as the run's
  `per_scenario.jsonl` (and `run.json`)."""
  errors = output_dir / f'{_rows_name(process, processes)}.failed.json'
  _write_atomic(errors, json.dumps(failed))
  multihost_utils.sync_global_devices('cplanner_evaluate_rows_written')
  rows, failed = [], []
  for p in range(processes):
    name = _rows_name(p, processes)
    rows += resumable_rows(output_dir, fingerprint, name)
    failed += json.loads((output_dir / f'{name}.failed.json').read_text())
  rows.sort(key=lambda row: row['index'])
  if process == 0 and rows:
    _write_atomic(output_dir / RUN_FILE, json.dumps(fingerprint, indent=2))
    _write_atomic(output_dir / ROWS_FILE,
                  ''.join(json.dumps(r) + '\n' for r in rows))
  # Nobody starts another run in this directory before the gather is read.
  multihost_utils.sync_global_devices('cplanner_evaluate_rows_gathered')
  return rows, failed


def _write_atomic(path: pathlib.Path, text: str) -> None:
  tmp = path.with_name(path.name + '.tmp')
  tmp.write_text(text)
  tmp.replace(path)


def resumable_rows(output_dir: pathlib.Path, fingerprint: dict,
                   rows_name: str = ROWS_FILE) -> list:
  """The complete rows a killed run of the same config left in
  `output_dir / rows_name` (a torn last line is dropped); [] for another
  run's."""
  rows_path = output_dir / rows_name
  run_path = output_dir / _run_name(rows_name)
  if not (rows_path.exists() and run_path.exists()):
    return []
  try:
    same = json.loads(run_path.read_text()) == json.loads(
        json.dumps(fingerprint))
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


def _run_name(rows_name: str) -> str:
  """The fingerprint file beside a rows file."""
  return RUN_FILE + rows_name[len(ROWS_FILE):]


def _open_rows(output_dir: pathlib.Path, fingerprint: dict, rows_name: str,
               append: bool):
  """`rows_name` for writing, with the run's fingerprint beside it; when
  resuming, rewritten to its complete rows first."""
  rows_path = output_dir / rows_name
  if append:
    rows = resumable_rows(output_dir, fingerprint, rows_name)
    rows_path.write_text(''.join(json.dumps(r) + '\n' for r in rows))
    return open(rows_path, 'a')
  (output_dir / _run_name(rows_name)).write_text(
      json.dumps(fingerprint, indent=2))
  return open(rows_path, 'w')


def batch_rows(batch: datatypes.Scenario, out: dict, real: int, label: str,
               sim_config: SimConfig, thresholds) -> list[dict]:
  """The `per_scenario.jsonl` rows of the first `real` scenarios of a
  batch, from `make_batch_rollout`'s output (host arrays)."""
  intentions = episode.sdc_intention(batch.log_trajectory,
                                     np.asarray(batch.sdc_index))
  return [_row(batch, out, i, intentions[i], label, sim_config, thresholds)
          for i in range(real)]


def _row(batch, out, i, intention, label, sim_config, thresholds) -> dict:
  ep = jax.tree.map(lambda a: a[i], out['episode'])
  row = {
      'scenario_id': datatypes.decode_scenario_id(batch.scenario_id[i]),
      'policy': label,
      'agents': sim_config.agents,
      'off_road': bool(ep.off_road),
      'collision': bool(ep.collision),
      'progress': float(ep.progress),
  }
  for x, arrived in zip(thresholds, np.asarray(ep.arrival)):
    row[f'ar_{x}'] = bool(arrived)
  row['mAR'] = float(ep.mean_arrival)
  row['intention'] = episode.INTENTIONS[int(intention)]
  first = datatypes.CURRENT_TIME_INDEX
  num = out['steps']['progress'].value.shape[-1]
  row['steps'] = {'frames': list(range(first, first + num))}
  for name in STEP_METRICS:
    row['steps'][name] = _step_row(
        jax.tree.map(lambda a: a[i], out['steps'][name]))
  return row


def _cache_size(jitted) -> int | None:
  size = getattr(jitted, '_cache_size', None)
  return size() if callable(size) else None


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


def main(argv):
  del argv
  from absl import flags  # pylint: disable=g-import-not-at-top
  # The table runs the evaluator once per method and seed.
  from cplanner_jax import reproduce  # pylint: disable=g-import-not-at-top
  cli.quiet_logging()
  cli.initialize_distributed()
  config = flags.FLAGS.config
  try:
    if reproduce.is_reproduce_config(config):
      reproduce.run(config)
    else:
      evaluate(config)
  except (NoScenariosError, CheckpointError, FileNotFoundError,
          checkpoint.CheckpointRestoreError) as error:
    raise SystemExit(f'evaluate: {error}') from None


if __name__ == '__main__':
  from absl import app  # pylint: disable=g-import-not-at-top
  from absl import flags  # pylint: disable=g-import-not-at-top
  from ml_collections import config_flags  # pylint: disable=g-import-not-at-top

  config_flags.DEFINE_config_file('config', None, 'evaluation config file',
                                  lock_config=True)
  flags.mark_flags_as_required(['config'])
  app.run(main)
