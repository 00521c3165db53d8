"""The trainer's closed-loop validation: the selection split and its rules.

Every `eval_every` steps the trainer drives the evaluator
(`evaluation.Evaluator`, the rollout the evaluation tables use) with the
EMA parameters on the first `validation.num_scenarios` scenarios of
`validation.path`, read once, and keeps the best checkpoint by
`validation.best_metric`. That split selects checkpoints, so it must not be
one the tables report (`validation.reported_paths`, `check_selection`).
"""

from __future__ import annotations

import json
import os
import pathlib
from typing import Any, Callable

import jax
import ml_collections

from cplanner_jax import evaluation
from cplanner_jax import generative
from cplanner_jax import tokenize
from cplanner_jax.data import datatypes
from cplanner_jax.data import reader
from cplanner_jax.models import Planner
from cplanner_jax.planning import policy as policy_lib
from cplanner_jax.scenarios import generate as generate_lib
from cplanner_jax.sim.config import SimConfig


def _split_files(spec: str) -> set[str]:
  try:
    return {os.path.realpath(p) for p in reader.expand_spec(spec)}
  except FileNotFoundError:
    return set()


def _generator_stream(spec: str) -> tuple | None:
  """(suite version, split, seed) of a generated split (its manifest beside
  the shards), or None (real WOMD, or not generated yet). Scenario i of a
  generated split depends on these and i alone, so two splits of one stream
  share their first scenarios."""
  manifest = pathlib.Path(spec).parent / generate_lib.MANIFEST
  if not manifest.is_file():
    return None
  try:
    m = json.loads(manifest.read_text())
    return (m['version'], m['split'], int(m['seed']))
  except (ValueError, KeyError, TypeError) as error:
    raise ValueError(f'{manifest}: not a generator manifest ({error})'
                     ) from None


def same_split(a: str, b: str) -> str | None:
  """Why reader specs `a` and `b` hold the same scenarios, or None: the same
  spec, a shared file, or the same generator stream."""
  if os.path.normpath(os.path.abspath(a)) == os.path.normpath(
      os.path.abspath(b)):
    return 'the same path'
  shared = _split_files(a) & _split_files(b)
  if shared:
    return f'{len(shared)} shared files (e.g. {sorted(shared)[0]})'
  stream_a, stream_b = _generator_stream(a), _generator_stream(b)
  if stream_a is not None and stream_a == stream_b:
    version, split, seed = stream_a
    return (f'the same generated stream (suite {version}, split {split!r}, '
            f'seed {seed}: the same scenarios by index)')
  return None


def check_selection(config: ml_collections.ConfigDict) -> None:
  """Raises ValueError unless the split that selects checkpoints
  (`validation.path`) and the training split (`data.train_path`) both
  differ from every split the tables report (`validation.reported_paths`;
  a config without it, written before it existed, is not checked)."""
  reported = config.validation.get('reported_paths') or ()
  used = (('config.validation.path', str(config.validation.path)),
          ('config.data.train_path', str(config.data.train_path)))
  for name, spec in used:
    if name == 'config.validation.path' and not (
        config.validation.num_scenarios):
      continue
    for other in reported:
      why = same_split(spec, str(other))
      if why:
        raise ValueError(
            f'{name}={spec!r} and the reported split {other!r} (config.'
            f'validation.reported_paths) are {why}: a split the tables '
            'report must not train or select checkpoints; generate a '
            'selection split with another --seed (configs/demo.py\'s '
            'docstring has the command)')


def load_validation(validation: ml_collections.ConfigDict,
                    padding: datatypes.PaddingConfig,
                    tokenizer: tokenize.TokenizerConfig):
  """(scenarios [V], statics [V]) of the fixed validation shard: the first
  `validation.num_scenarios` of `validation.path` (a training config's
  `validation` section), padded to `padding` (its `data` section's)."""
  scenarios = []
  for scenario in reader.read_scenarios(validation.path, padding=padding,
                                        skip_bad=True):
    scenarios.append(scenario)
    if len(scenarios) == validation.num_scenarios:
      break
  if not scenarios:
    raise FileNotFoundError(f'config.validation.path={validation.path!r}: '
                            'no scenario was read')
  batch = datatypes.stack_scenarios(scenarios)
  datatypes.check_scenario(batch)
  statics = tokenize.build_static_batch(batch, tokenizer)
  return batch, statics


def make_validation(validation: ml_collections.ConfigDict,
                    sim_config: SimConfig, padding: datatypes.PaddingConfig,
                    planner: Planner,
                    generative_config: generative.GenerativeConfig,
                    sampler: policy_lib.PolicyConfig
                    ) -> Callable[[Any], dict]:
  """`fn(ema_params) -> summary` (the evaluator's summary dict) of the
  planner sampled as `sampler` on the validation shard (`load_validation`),
  in the closed loop of `sim_config` (`validation.sim`, converted by the
  trainer) and scored with `validation`'s `metrics`, `chunk_size` and
  `seed`; `ema_params` replicated over the trainer's mesh."""
  evaluator = evaluation.Evaluator.from_config(
      validation, policy_lib.make_policy(planner, generative_config, sampler),
      sim_config=sim_config, tokenizer=planner.tokenizer, label='validation')
  scenarios, statics = load_validation(validation, padding, planner.tokenizer)
  scenarios, statics = jax.device_put((scenarios, statics),
                                      jax.local_devices()[0])

  def validate(ema_params):
    # Every process runs the whole shard on its first local device (the
    # same numbers everywhere); process 0 reports them.
    local = jax.tree.map(lambda a: a.addressable_data(0), ema_params)
    return evaluator.evaluate_batch(scenarios, local, statics)

  return validate


def validation_values(summary: dict) -> dict:
  """What the trainer logs and selects by: the summary's metrics over all
  episodes."""
  overall = summary['all']
  return {k: overall[k] for k in ('OR', 'CR', 'PR', 'mAR', 'failure')}
