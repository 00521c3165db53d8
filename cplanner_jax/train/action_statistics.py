"""The action standardisation's statistics, fitted on the training data.

    config = action_statistics.fit_config(config, builder)

`planner.action.standardize` (the default) asks the trainer to encode
actions at mean 0 and std sigma_data per dimension (`models/actions.py`).
The mean and std are those of the range-normalised (clipped to [-1, 1], as
the training targets are; under `action.residual` dx relative to the logged
speed) logged expert steps of the SDC at every frame the
samples may be drawn at (`data.frame_range`, steps with both frames valid),
over every scenario of the training split: the targets the planner would
see without perturbation. They are computed once per dataset and cached in
its TFDS directory (keyed by the frame range and the action ranges), then
written into the run's config (`planner.action.mean`, `.std`), so that the
workdir's config.json rebuilds the same encoding at evaluation.
"""

from __future__ import annotations

import hashlib
import json
import pathlib

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np
from jax.experimental import multihost_utils

from cplanner_jax.models import actions as actions_lib
from cplanner_jax.train import dataset as dataset_lib

# Scenarios per jitted call (the last chunk is padded and masked).
CHUNK = 64
CACHE_PREFIX = 'action_statistics'


def step_targets(log_trajectory, is_sdc, frame_range: tuple[int, int],
                 space: actions_lib.ActionSpace):
  """The range-normalised expert steps of scenarios `[B]`.

  Args:
    log_trajectory: `[B, N, T]`.
    is_sdc: `[B, N]` bool.
    frame_range: (first, last) frame, inclusive.
    space: the ranges (its statistics are not used).

  Returns:
    (targets [B, F, 3] float32 on the ranges, clipped to [-1, 1]; mask
    [B, F] bool), F = last - first + 1.
  """
  frames = jnp.arange(frame_range[0], frame_range[1] + 1)
  sdc = jnp.argmax(is_sdc, axis=-1)

  def one(log, sdc, t):
    targets, mask = actions_lib.expert_action_targets(log, sdc, t, 1)
    # The logged speed: what the ego token shows on a log-replay state.
    speed = jnp.hypot(log.vel_x[sdc, t], log.vel_y[sdc, t])
    return targets[0], mask[0], speed

  per_frame = jax.vmap(one, in_axes=(None, None, 0))
  targets, mask, speed = jax.vmap(per_frame, in_axes=(0, 0, None))(
      log_trajectory, sdc, frames)
  ranges = actions_lib.ActionSpace(low=space.low, high=space.high,
                                   residual=space.residual,
                                   residual_range=space.residual_range)
  return actions_lib.normalize(targets, ranges, clip=True,
                               ego_speed=speed), mask


def moments(values: np.ndarray
            ) -> tuple[tuple[float, ...], tuple[float, ...], int]:
  """(mean [3], std [3], count) of the steps `values [M, 3]`; the std is
  floored at `actions.MIN_STD`.

  Raises:
    ValueError: no step (M = 0).
  """
  values = np.asarray(values, np.float64).reshape(-1, actions_lib.ACTION_DIM)
  if not len(values):
    raise ValueError('action statistics: the training split has no valid '
                     'SDC step in config.data.frame_range')
  std = np.maximum(values.std(axis=0), actions_lib.MIN_STD)
  return (tuple(float(v) for v in values.mean(axis=0)),
          tuple(float(v) for v in std), int(len(values)))


def _cache_path(builder: dataset_lib.ScenarioDatasetBuilder, split: str,
                frame_range, space: actions_lib.ActionSpace) -> pathlib.Path:
  spec = {'split': split, 'frame_range': [int(f) for f in frame_range],
          'low': list(space.low), 'high': list(space.high)}
  if space.residual:  # absent otherwise: older caches keep their keys
    spec['residual_range'] = list(space.residual_range)
  digest = hashlib.sha256(json.dumps(spec, sort_keys=True).encode())
  return (pathlib.Path(str(builder.data_dir)) /
          f'{CACHE_PREFIX}-{digest.hexdigest()[:12]}.json')


def dataset_statistics(builder: dataset_lib.ScenarioDatasetBuilder,
                       split: str, frame_range: tuple[int, int],
                       space: actions_lib.ActionSpace) -> dict:
  """{'mean': [3], 'std': [3], 'num_steps': int} of a prepared split,
  read from its cache or computed (and cached) by one pass over it."""
  path = _cache_path(builder, split, frame_range, space)
  if path.exists():
    return json.loads(path.read_text())
  source = builder.as_data_source(split)
  like = builder.template
  fn = jax.jit(lambda log, sdc: step_targets(log, sdc, tuple(frame_range),
                                             space))
  steps = []
  for start in range(0, len(source), CHUNK):
    indices = list(range(start, min(start + CHUNK, len(source))))
    examples = [dataset_lib.from_features(source[i], like) for i in indices]
    # Pad the chunk with its first scenario, masked, for one compile.
    padded = examples + [examples[0]] * (CHUNK - len(examples))
    stacked = jax.tree.map(lambda *a: np.stack(a), *padded)
    targets, mask = jax.device_get(fn(stacked.log_trajectory,
                                      stacked.object_metadata.is_sdc))
    mask = np.asarray(mask) & (np.arange(CHUNK) < len(examples))[:, None]
    steps.append(np.asarray(targets)[mask])
  mean, std, count = moments(np.concatenate(steps))
  stats = {'mean': list(mean), 'std': list(std), 'num_steps': count}
  tmp = path.with_suffix('.tmp')
  tmp.write_text(json.dumps(stats, indent=2))
  tmp.replace(path)
  return stats


def fit_config(config: ml_collections.ConfigDict,
               builder: dataset_lib.ScenarioDatasetBuilder,
               split: str = 'train') -> ml_collections.ConfigDict:
  """`config` with `planner.action.mean` and `.std` fitted on `split`, when
  `planner.action.standardize` is on and they are not set (a resumed run
  fits the same values again from the same data; given values are kept).
  Process 0 computes; the others read its cache."""
  action = config.planner.action
  if not action.get('standardize', False) or action.get('mean') is not None:
    return config
  frame_range = tuple(int(f) for f in config.data.frame_range)
  space = actions_lib.ActionSpace.from_config(action)
  if jax.process_index() == 0:
    stats = dataset_statistics(builder, split, frame_range, space)
  if jax.process_count() > 1:
    multihost_utils.sync_global_devices('cplanner_action_statistics')
  if jax.process_index() != 0:
    stats = dataset_statistics(builder, split, frame_range, space)
  config = config.copy_and_resolve_references()
  config.planner.action.mean = tuple(stats['mean'])
  config.planner.action.std = tuple(stats['std'])
  return config
