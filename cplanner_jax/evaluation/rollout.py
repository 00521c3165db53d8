"""The evaluator's jitted closed-loop rollout and its per-scenario rows.

`make_batch_rollout` drives a policy through a batch of scenarios and
scores the SDC (the protocol's per-step metrics and the episode
aggregates); `batch_rows` turns its output into `per_scenario.jsonl` rows.
A scenario's random stream is `fold_in(seed, its stream index)`
(`index_keys`), so its result does not depend on the batch, the chunk or
the device count.
"""

from __future__ import annotations

from typing import Callable

import jax
import jax.numpy as jnp
import numpy as np
from jax.sharding import PartitionSpec

from cplanner_jax import sharding
from cplanner_jax import tokenize
from cplanner_jax.data import datatypes
from cplanner_jax.sim import env
from cplanner_jax.sim import metrics as metrics_lib
from cplanner_jax.sim import waymax_adapter
from cplanner_jax.sim.config import SimConfig
from cplanner_jax.sim.metrics import episode
from cplanner_jax.tokenize.config import TokenizerConfig

STEP_METRICS = metrics_lib.PROTOCOL_METRICS
TRAJECTORY_FIELDS = ('x', 'y', 'yaw', 'vel_x', 'vel_y', 'valid')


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


def batch_rows(batch: datatypes.Scenario, out: dict, real: int, label: str,
               sim_config: SimConfig, thresholds) -> list[dict]:
  """The `per_scenario.jsonl` rows of the first `real` scenarios of a
  batch, from `make_batch_rollout`'s output (host arrays)."""
  intentions = episode.sdc_intention(batch.log_trajectory,
                                     np.asarray(batch.sdc_index))
  return [_row(batch, out, i, intentions[i], label, sim_config, thresholds)
          for i in range(real)]


def _step_row(result: metrics_lib.MetricResult) -> list:
  value = np.asarray(result.value, np.float64)
  valid = np.asarray(result.valid)
  return [round(float(v), 4) if ok else None for v, ok in zip(value, valid)]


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
