"""The trainer: one jitted data-parallel step, checkpoints, validation.

    python -m cplanner_jax.train --config configs/demo.py --workdir runs/demo

`train(config, workdir)`:
  1. generates the embedded suite's training and validation splits if the
     config reads them from their default location and they are not there
     yet (`first_run.ensure_data`), builds the TFDS training dataset from
     `config.data.train_path` if it is not on disk yet (process 0; the
     others wait), fits the action standardisation on it
     (`action_statistics`, cached beside it; written into the workdir's
     config.json), and opens grain's loader on this process's shard;
  2. restores the latest checkpoint of `workdir` if there is one (params,
     optimiser, EMA, RNG and the loader's position), so a killed run
     restarted with the same command goes on exactly where it was;
  3. runs `num_train_steps` jitted steps over a mesh of every device (the
     batch split over the 'data' axis, the state replicated): sample frames
     (log replay, perturbed starts, and states the policy itself reaches
     with `data.aggregation`) and tokenize them in the graph, the planner's
     loss, clipping and AdamW on a warm-up + cosine schedule
     (`learning_rate_schedule`), the EMA of the weights;
  4. every `eval_every` steps, drives the evaluator (`evaluation.Evaluator`,
     `validation.py`) with the EMA parameters on the fixed selection split
     `validation.path` (refused when it is one of
     `validation.reported_paths`, the splits the tables report), logs OR,
     CR, PR and mAR, and keeps the best checkpoint by
     `validation.best_metric`;
  5. stops with a message naming the step at the first NaN or Inf loss.
"""

from __future__ import annotations

import json
import math
import pathlib
import time
from typing import Any

import jax
import jax.numpy as jnp
import ml_collections
import optax
import orbax.checkpoint as ocp
from flax import struct
from jax.experimental import multihost_utils

from cplanner_jax import sharding
from cplanner_jax import tokenize
from cplanner_jax.data import datatypes
from cplanner_jax.models import actions as actions_lib
from cplanner_jax.models import example_observation, make_planner
from cplanner_jax.planning import policy as policy_lib
from cplanner_jax.planning import checkpoint as ckpt
from cplanner_jax.sim.config import sim_config_from
from cplanner_jax.train import action_statistics
from cplanner_jax.train import dataset as dataset_lib
from cplanner_jax.train import first_run
from cplanner_jax.train import loader as loader_lib
from cplanner_jax.train import losses
from cplanner_jax.train import samples as samples_lib
from cplanner_jax.train import validation as validation_lib

BEST_METRICS = ('CR', 'OR', 'PR', 'mAR', 'failure')


class TrainingDivergedError(RuntimeError):
  """The loss became NaN or Inf."""


@struct.dataclass
class TrainState:
  """Everything a resumed run needs besides the loader position.

  Attributes:
    step: [] int32, optimiser steps taken.
    params: the planner's parameters.
    ema_params: their exponential moving average.
    opt_state: optax state.
    rng: the run's base PRNG key (step keys are `fold_in(rng, step)`).
  """

  step: Any
  params: Any
  ema_params: Any
  opt_state: Any
  rng: Any


# Names accepted for `config.optimizer.schedule`.
SCHEDULES = ('warmup_cosine', 'onecycle')


def learning_rate_schedule(config: ml_collections.ConfigDict,
                           num_steps: int) -> optax.Schedule:
  """The learning rate per step, peak `optimizer.learning_rate`.

  'warmup_cosine' (the default): linear from 0 over `warmup_fraction` of
  the run, then a cosine to `final_fraction` of the peak at the last step,
  so the weights still move at the end and the EMA averages a moving
  trajectory. 'onecycle': PyTorch's OneCycleLR (cosine; the schedule of
  configs written before 'warmup_cosine', which an absent `schedule` field
  still means), ending at peak / (div_factor * final_div_factor).
  """
  opt = config.optimizer
  num_steps = max(int(num_steps), 1)
  name = opt.get('schedule', 'onecycle')
  if name not in SCHEDULES:
    raise ValueError(f'config.optimizer.schedule={name!r}: expected one of '
                     f'{SCHEDULES}')
  if name == 'onecycle':
    return optax.cosine_onecycle_schedule(
        transition_steps=num_steps, peak_value=opt.learning_rate,
        pct_start=opt.pct_start, div_factor=opt.div_factor,
        final_div_factor=opt.final_div_factor)
  if not 0.0 <= opt.warmup_fraction < 1.0:
    raise ValueError(f'config.optimizer.warmup_fraction='
                     f'{opt.warmup_fraction}: expected in [0, 1)')
  if not 0.0 <= opt.final_fraction <= 1.0:
    raise ValueError(f'config.optimizer.final_fraction='
                     f'{opt.final_fraction}: expected in [0, 1]')
  warmup = int(round(opt.warmup_fraction * num_steps))
  # optax's decay_steps counts the warm-up; the cosine ends at the last
  # step taken (num_steps - 1), where the rate is final_fraction x peak.
  return optax.warmup_cosine_decay_schedule(
      init_value=0.0, peak_value=opt.learning_rate, warmup_steps=warmup,
      decay_steps=max(num_steps - 1, warmup + 1),
      end_value=opt.learning_rate * opt.final_fraction)


def weight_decay_mask(params: Any) -> Any:
  """True for the leaves AdamW decays: the weight matrices ('kernel' of
  every Dense, attention projection and GRU gate). Biases, LayerNorm
  scales and offsets and the learned embeddings (`nn.Embed` tables, the
  position embedding, the CLS token) are not decayed: shrinking a
  LayerNorm scale or a bias toward 0 is not a smoothness prior on the
  function, it only fights the normalisation or shifts the outputs."""
  return jax.tree_util.tree_map_with_path(
      lambda path, _: getattr(path[-1], 'key', None) == 'kernel', params)


def make_optimizer(config: ml_collections.ConfigDict,
                   schedule: optax.Schedule) -> optax.GradientTransformation:
  """Clipping, then AdamW on `schedule` (weight decay on
  `weight_decay_mask`'s leaves; 0, or a config without the field, is
  Adam)."""
  opt = config.optimizer
  weight_decay = float(opt.get('weight_decay', 0.0))
  if weight_decay < 0:
    raise ValueError(f'config.optimizer.weight_decay={weight_decay}: '
                     'expected >= 0')
  if weight_decay == 0:
    update = optax.adam(schedule, b1=opt.b1, b2=opt.b2, eps=opt.eps)
  else:
    update = optax.adamw(schedule, b1=opt.b1, b2=opt.b2, eps=opt.eps,
                         weight_decay=weight_decay, mask=weight_decay_mask)
  return optax.chain(optax.clip_by_global_norm(opt.grad_clip_norm), update)


def ema_decay_at(config: ml_collections.ConfigDict,
                 step: jax.Array) -> jax.Array:
  """The EMA decay of optimiser step `step` (0-based): `ema_decay`, capped
  by (1 + step) / (10 + step) when `ema_warmup` is on, so the average of a
  short run is not dominated by the initial weights (at decay 0.999 they
  would keep 0.999^1000 = 37 % of the weight after 1,000 steps).

  Returns:
    [] float32.
  """
  decay = jnp.float32(config.ema_decay)
  if not config.get('ema_warmup', False):
    return decay
  step = jnp.asarray(step, jnp.float32)
  return jnp.minimum(decay, (1.0 + step) / (10.0 + step))


def sample_config(data: ml_collections.ConfigDict,
                  tokenizer: tokenize.TokenizerConfig,
                  action_space: actions_lib.ActionSpace
                  ) -> samples_lib.SampleConfig:
  """The samples of a config's `data` section, tokenized by `tokenizer`
  and encoded in `action_space` (the config's `tokenizer` and
  `planner.action`, converted by the caller). Fields an older config.json
  lacks (`aggregation`, `correction_steps`, `correction_max_accel`,
  `perturbation.drift_steps`)
  take the dataclasses' defaults: aggregation off, and with perturbation
  off (those configs' `probability` 0) the samples are the log replay's,
  key for key."""
  aggregation = data.get('aggregation')
  return samples_lib.SampleConfig(
      frames_per_scenario=int(data.frames_per_scenario),
      frame_range=tuple(int(f) for f in data.frame_range),
      tokenizer=tokenizer,
      action_space=action_space,
      perturbation=samples_lib.PerturbationConfig(
          **data.perturbation.to_dict()),
      aggregation=samples_lib.AggregationConfig(
          **({} if aggregation is None else aggregation.to_dict())),
      correction_steps=int(data.get('correction_steps',
                                    samples_lib.SampleConfig.correction_steps)),
      correction_max_accel=float(data.get(
          'correction_max_accel',
          samples_lib.SampleConfig.correction_max_accel)),
      at_rest_weight=float(data.get('at_rest_weight',
                                    samples_lib.SampleConfig.at_rest_weight)))


def action_loss_weights(config: ml_collections.ConfigDict
                        ) -> tuple[float, float, float]:
  """`config.action_loss_weights` (dx, dy, dyaw), all 1 when absent (a
  config.json written before the option)."""
  weights = tuple(float(w) for w in config.get('action_loss_weights',
                                               (1.0, 1.0, 1.0)))
  if len(weights) != 3 or min(weights) < 0 or max(weights) == 0:
    raise ValueError(f'config.action_loss_weights={weights}: expected 3 '
                     'weights (dx, dy, dyaw), >= 0, not all 0')
  return weights


def check_config(config: ml_collections.ConfigDict) -> None:
  action_loss_weights(config)
  for name in ('num_train_steps', 'batch_size', 'eval_every',
               'checkpoint_every'):
    if int(config[name]) < 1:
      raise ValueError(f'config.{name}={config[name]}: expected >= 1')
  if config.validation.best_metric not in BEST_METRICS:
    raise ValueError(f'config.validation.best_metric='
                     f'{config.validation.best_metric!r}: expected one of '
                     f'{BEST_METRICS}')
  if config.validation.best_mode not in ('min', 'max'):
    raise ValueError("config.validation.best_mode: expected 'min' or 'max'")
  validation_lib.check_selection(config)
  num_devices = jax.device_count()
  if config.batch_size % num_devices:
    raise ValueError(f'config.batch_size={config.batch_size} must be a '
                     f'multiple of the {num_devices} devices')


def _check_student_fits(student, generative_config, teacher, teacher_params,
                        teacher_config, tokenizer) -> None:
  """Raises ValueError, naming the fields, unless the distilled student
  can start from the teacher's weights: the same parameter shapes, and the
  teacher's time feature."""
  observation = example_observation((1,), tokenizer)
  shapes = jax.eval_shape(lambda: student.init(jax.random.PRNGKey(0),
                                               observation))['params']
  ours = jax.tree.map(lambda x: x.shape, shapes)
  theirs = jax.tree.map(lambda x: tuple(x.shape), teacher_params)
  if jax.tree.structure(ours) != jax.tree.structure(theirs) or (
      jax.tree.leaves(ours) != jax.tree.leaves(theirs)):
    raise ValueError('config.init_from_teacher: the student planner '
                     '(config.planner) and the teacher '
                     f'(config.teacher_checkpoint, size '
                     f'{teacher_config.planner.size!r}) differ in their '
                     'parameters; give them the same size, or set '
                     'config.init_from_teacher=False')
  time_scale = generative_config.consistency.schedule.time_scale
  c_noise = float(teacher_config.generative.edm.c_noise_scale)
  if time_scale != c_noise:
    raise ValueError(
        'config.init_from_teacher: the student feeds its network '
        f'generative.schedule.time_scale={time_scale} x ln t, the teacher '
        f'generative.edm.c_noise_scale={c_noise} x ln sigma; set '
        f'--config.generative.schedule.time_scale={c_noise} (or '
        'config.init_from_teacher=False)')


def distills(config: ml_collections.ConfigDict) -> bool:
  """Whether the run is consistency distillation from a teacher."""
  return (config.planner.kind == 'consistency'
          and config.generative.loss == 'distill')


def with_teacher_actions(config: ml_collections.ConfigDict,
                         teacher_config: ml_collections.ConfigDict
                         ) -> ml_collections.ConfigDict:
  """`config` encoding actions as the teacher does: the teacher's denoiser
  defines the distillation targets in its own action encoding, so its
  standardisation (or its absence, for a teacher from before it) is the
  student's too."""
  config = config.copy_and_resolve_references()
  theirs = teacher_config.planner.action
  config.planner.action.standardize = bool(theirs.get('standardize', False))
  for name in ('mean', 'std'):
    value = theirs.get(name, None)
    config.planner.action[name] = None if value is None else tuple(value)
  config.planner.action.compand = tuple(theirs.get('compand', None) or ())
  return config


class Trainer:
  """The pieces of one run (built once; `train` drives them).

  The config's sections become the library's dataclasses here, once, and
  go down typed: `tokenizer` (`config.tokenizer`), `padding`
  (`config.data`), `action_space` (`config.planner.action`, as the planner
  holds it), `samples` (`config.data` with those two) and `generative`.
  The action encoding is the one part that changes after the start: a
  distilled student takes its teacher's, and `prepare_data` fits the
  standardisation on the training data (`_set_config` rebuilds what
  depends on it).
  """

  def __init__(self, config: ml_collections.ConfigDict, workdir):
    check_config(config)
    self.workdir = pathlib.Path(workdir)
    self.tokenizer = tokenize.TokenizerConfig.from_config(config.tokenizer)
    self.padding = datatypes.PaddingConfig.from_section(config.data)
    self.generative = ckpt.generative_config(config)
    self.num_steps = int(config.num_train_steps)
    self.schedule = learning_rate_schedule(config, self.num_steps)
    self.optimizer = make_optimizer(config, self.schedule)
    self.mesh = sharding.make_mesh()
    self.teacher = None
    if not distills(config):
      self._set_config(config)
    else:
      if not config.teacher_checkpoint:
        raise ValueError("loss='distill' needs config.teacher_checkpoint "
                         '(a trained diffusion_planner workdir)')
      teacher, teacher_params, teacher_config = ckpt.load_planner(
          config.teacher_checkpoint, 'config.teacher_checkpoint')
      if teacher.kind != 'diffusion':
        raise ValueError(f'config.teacher_checkpoint='
                         f'{config.teacher_checkpoint!r} holds a '
                         f'{teacher.kind!r} planner; distillation needs a '
                         'diffusion one')
      self._set_config(with_teacher_actions(config, teacher_config))
      if self.config.init_from_teacher:
        _check_student_fits(self.planner, self.generative, teacher,
                            teacher_params, teacher_config, self.tokenizer)
      self.teacher = (teacher, sharding.replicate(teacher_params, self.mesh))
    self.step_fn = self._make_step()

  def _set_config(self, config: ml_collections.ConfigDict) -> None:
    """`config` and the pieces that depend on its action encoding."""
    self.config = config
    self.planner = make_planner(config.planner, self.tokenizer)
    self.action_space = self.planner.action_space
    self.samples = sample_config(config.data, self.tokenizer,
                                 self.action_space)
    if self.samples.at_rest_weight != 1.0:
      losses.check_weighted(self.planner, self.generative,
                            'config.data.at_rest_weight')

  def prepare_data(self) -> dataset_lib.ScenarioDatasetBuilder:
    """The training dataset (`prepare_dataset`), with the action
    standardisation fitted on it (`action_statistics.fit_config`) unless
    the run distils (a student keeps its teacher's encoding): from then on
    the planner, the samples and the step encode actions with the fitted
    statistics, and `config` holds them (for the workdir's config.json)."""
    builder = prepare_dataset(self.config.data, self.tokenizer, self.padding)
    if not distills(self.config):
      fitted = action_statistics.fit_config(self.config, builder)
      if fitted is not self.config:
        self._set_config(fitted)
        self.step_fn = self._make_step()
    return builder

  # -- state --------------------------------------------------------------

  def init_state(self) -> TrainState:
    rng = jax.random.PRNGKey(int(self.config.seed))
    observation = example_observation((1,), self.tokenizer)

    @jax.jit
    def init(rng):
      k_init, k_run = jax.random.split(rng)
      params = self.planner.init(k_init, observation)['params']
      if self.teacher is not None and self.config.init_from_teacher:
        params = jax.tree.map(jnp.copy, self.teacher[1])
      # The EMA starts as a copy: the step donates the state, and two
      # leaves sharing one buffer cannot both be donated.
      return TrainState(step=jnp.int32(0), params=params,
                        ema_params=jax.tree.map(jnp.copy, params),
                        opt_state=self.optimizer.init(params), rng=k_run)

    # Eager `init` of the paper-size planner takes tens of seconds of op
    # dispatch; compiled it takes a fraction of that.
    return init(rng)

  def _make_step(self):
    planner, gen, sample_cfg = self.planner, self.generative, self.samples
    optimizer = self.optimizer
    config = self.config
    teacher_planner = None if self.teacher is None else self.teacher[0]
    action_weights = action_loss_weights(config)
    drive = None
    if sample_cfg.aggregation.frames:
      drive = policy_lib.make_policy(planner, gen, self.policy_config())

    def step(state: TrainState, batch: dataset_lib.TrainingScenario,
             teacher_params):
      key = jax.random.fold_in(state.rng, state.step)
      k_samples, k_loss = jax.random.split(key)
      policy = None
      if drive is not None:
        # The aggregated states are those the policy being trained reaches
        # now (no gradient flows through the rollout).
        weights = jax.lax.stop_gradient(
            state.ema_params if sample_cfg.aggregation.params == 'ema'
            else state.params)
        policy = lambda observation, rng: drive(weights, observation,
                                                rng).data
      samples = samples_lib.make_samples(batch, k_samples, sample_cfg,
                                         policy)
      teacher = (None if teacher_planner is None else
                 (teacher_planner, teacher_params))

      def loss_fn(params):
        return losses.planner_loss(
            planner, gen, params, samples, k_loss, step=state.step,
            target_params=state.ema_params, teacher=teacher,
            action_weights=action_weights)

      (loss, aux), grads = jax.value_and_grad(loss_fn, has_aux=True)(
          state.params)
      updates, opt_state = optimizer.update(grads, state.opt_state,
                                            state.params)
      params = optax.apply_updates(state.params, updates)
      decay = ema_decay_at(config, state.step)
      ema = jax.tree.map(lambda e, p: decay * e + (1.0 - decay) * p,
                         state.ema_params, params)
      grad_norm = optax.tree.norm(grads)
      finite = jnp.isfinite(loss) & jnp.isfinite(grad_norm)
      updated = TrainState(step=state.step + 1, params=params,
                           ema_params=ema, opt_state=opt_state,
                           rng=state.rng)
      # A non-finite step leaves the state as it was: the run stops there
      # with its last good state.
      new_state = jax.tree.map(lambda n, o: jnp.where(finite, n, o),
                               updated, state)
      metrics = {'loss': loss, 'grad_norm': grad_norm, 'finite': finite,
                 'target_valid': jnp.mean(samples.mask.astype(jnp.float32)),
                 **{k: jnp.asarray(v, jnp.float32) for k, v in aux.items()}}
      return new_state, metrics

    replicated = sharding.replicated_sharding(self.mesh)
    data = sharding.data_sharding(self.mesh)
    return jax.jit(step, in_shardings=(replicated, data, replicated),
                   out_shardings=(replicated, replicated),
                   donate_argnums=(0,))

  def global_batch(self, local: dataset_lib.TrainingScenario):
    """This process's batch as one global array split over the mesh."""
    data = sharding.data_sharding(self.mesh)
    return jax.tree.map(
        lambda a: jax.make_array_from_process_local_data(data, a), local)

  # -- validation ---------------------------------------------------------

  def policy_config(self) -> policy_lib.PolicyConfig:
    """How validation (and aggregation) sample the planner in closed loop."""
    return policy_lib.PolicyConfig(
        steps=int(self.config.policy.steps),
        num_candidates=int(self.config.policy.num_candidates),
        max_accel=float(self.config.policy.max_accel))

  def make_validation(self):
    """`fn(ema_params) -> summary` (`validation.make_validation`) on
    `config.validation`, its scenarios read with `padding`."""
    validation = self.config.validation
    return validation_lib.make_validation(
        validation, sim_config_from(validation.sim.to_dict()), self.padding,
        self.planner, self.generative, self.policy_config())


# -- the loop -------------------------------------------------------------


def _is_main() -> bool:
  return jax.process_index() == 0


class _Log:
  """metrics.jsonl and TensorBoard on process 0; nothing elsewhere."""

  def __init__(self, workdir: pathlib.Path):
    self.jsonl = None
    self.writer = None
    if not _is_main():
      return
    self.jsonl = open(workdir / 'metrics.jsonl', 'a')
    try:
      import tensorboardX  # pylint: disable=g-import-not-at-top
      self.writer = tensorboardX.SummaryWriter(str(workdir / 'tensorboard'))
    except ImportError:
      print('train: tensorboardX is not installed; logging to '
            'metrics.jsonl only')

  def write(self, step: int, kind: str, values: dict):
    if self.jsonl is None:
      return
    row = {'step': step, 'kind': kind, 'time': time.time(), **values}
    self.jsonl.write(json.dumps(row) + '\n')
    self.jsonl.flush()
    if self.writer is not None:
      for name, value in values.items():
        if isinstance(value, (int, float)) and value is not None:
          self.writer.add_scalar(f'{kind}/{name}', value, step)
      self.writer.flush()

  def close(self):
    if self.jsonl is not None:
      self.jsonl.close()
    if self.writer is not None:
      self.writer.close()


def _progress(enabled: bool, total: int, initial: int):
  if not (enabled and _is_main()):
    return None
  import tqdm  # pylint: disable=g-import-not-at-top
  return tqdm.tqdm(total=total, initial=initial, unit='step', desc='train')


def save_state(checkpoints: ocp.CheckpointManager, step: int,
               state: TrainState, loader_state: dict) -> None:
  """One checkpoint of a run: the state, the loader's position and the EMA
  parameters on their own (what `checkpoint.load_planner` reads)."""
  checkpoints.save(step, args=ocp.args.Composite(
      state=ocp.args.StandardSave(state),
      loader=ocp.args.JsonSave(loader_state),
      ema=ocp.args.StandardSave(state.ema_params)))


def prepare_dataset(data: ml_collections.ConfigDict,
                    tokenizer: tokenize.TokenizerConfig,
                    padding: datatypes.PaddingConfig
                    ) -> dataset_lib.ScenarioDatasetBuilder:
  """The training dataset of a config's `data` section (`tfds_dir`,
  `train_path`, `record_format`), tokenized by `tokenizer` and padded to
  `padding`; built by process 0 if absent."""
  kwargs = dict(
      data_dir=str(data.tfds_dir), sources={'train': str(data.train_path)},
      tokenizer=tokenizer, padding=padding,
      record_format=data.record_format)
  if _is_main():
    builder = dataset_lib.prepare(**kwargs)
  if jax.process_count() > 1:
    multihost_utils.sync_global_devices('cplanner_dataset_prepared')
  if not _is_main():
    builder = dataset_lib.ScenarioDatasetBuilder(**kwargs)
  return builder


def check_resumed_encoding(workdir: pathlib.Path,
                           ours: actions_lib.ActionSpace) -> None:
  """Raises ValueError, naming the fields, if `workdir` holds checkpoints
  trained with another action encoding than `ours` (this run's
  `config.planner.action`; e.g. a run begun before standardisation,
  resumed with today's defaults)."""
  previous = workdir / ckpt.CONFIG_FILE
  kept = workdir / ckpt.CHECKPOINTS
  if not (previous.exists() and kept.is_dir() and any(kept.iterdir())):
    return
  # The workdir's own config.json: a file of its own, read here.
  theirs = actions_lib.ActionSpace.from_config(ml_collections.ConfigDict(
      json.loads(previous.read_text())).planner.action)
  if theirs != ours:
    raise ValueError(
        f'{workdir}: its checkpoints were trained with the action encoding '
        f'{theirs} ({previous}), this config gives {ours}; resume with '
        'the same config.planner.action (standardize, mean, std, '
        'compand), or '
        'train in a new workdir')


def train(config: ml_collections.ConfigDict, workdir) -> dict:
  """Trains (or resumes) `config` in `workdir`; returns the last metrics.

  Raises:
    TrainingDivergedError: a NaN or Inf loss (the message names the step).
    checkpoint.CheckpointRestoreError: the latest checkpoint of `workdir`
      does not read back.
  """
  check_config(config)
  first_run.ensure_data(config)
  trainer = Trainer(config, workdir)
  builder = trainer.prepare_data()
  config = trainer.config
  workdir = trainer.workdir
  check_resumed_encoding(workdir, trainer.action_space)
  if _is_main():
    ckpt.save_config(workdir, config)
  per_process = config.batch_size // jax.process_count()
  loader = loader_lib.make_loader(
      builder, 'train', batch_size=per_process, seed=int(config.seed),
      read_threads=int(config.data.read_threads),
      prefetch=int(config.data.prefetch))

  checkpoints = ckpt.manager(workdir / ckpt.CHECKPOINTS,
                             max_to_keep=int(config.keep_checkpoints))
  best = ckpt.manager(workdir / ckpt.BEST, max_to_keep=1,
                      best_metric=config.validation.best_metric,
                      best_mode=config.validation.best_mode,
                      items=('ema', 'metrics'))
  state = sharding.replicate(trainer.init_state(), trainer.mesh)
  latest = checkpoints.latest_step()
  if latest is not None:
    abstract = jax.tree.map(ocp.utils.to_shape_dtype_struct, state)
    restored = ckpt.restore(checkpoints, latest, ocp.args.Composite(
        state=ocp.args.StandardRestore(abstract),
        loader=ocp.args.JsonRestore()),
        f'To resume from the step before, move '
        f'{(workdir / ckpt.CHECKPOINTS / str(latest)).absolute()} out of '
        f'{workdir / ckpt.CHECKPOINTS}; or train from scratch in a new '
        '--workdir.')
    state = restored['state']
    loader.set_state(restored['loader'])
    if _is_main():
      print(f'train: resumed {workdir} at step {latest}')
  teacher_params = None if trainer.teacher is None else trainer.teacher[1]

  # validation.num_scenarios = 0 turns closed-loop validation (and the best
  # checkpoint) off: for throughput runs and the trainer's own tests.
  validate = (trainer.make_validation() if config.validation.num_scenarios
              else None)
  log = _Log(workdir)
  samples_per_step = config.batch_size * config.data.frames_per_scenario
  step_number = int(jax.device_get(state.step))
  bar = _progress(config.progress_bar, trainer.num_steps, step_number)
  last: dict = {}
  window_start, window_steps = time.perf_counter(), 0
  try:
    while step_number < trainer.num_steps:
      batch = trainer.global_batch(next(loader))
      state, metrics = trainer.step_fn(state, batch, teacher_params)
      loss = float(jax.device_get(metrics['loss']))
      if not math.isfinite(loss) or not bool(metrics['finite']):
        kept = checkpoints.latest_step()
        raise TrainingDivergedError(
            f'train: the loss is {loss} at step {step_number + 1} (grad norm '
            f'{float(metrics["grad_norm"])}); stopping. The parameters are '
            f'those before that step; the last checkpoint on disk is step '
            f'{kept} in {workdir / ckpt.CHECKPOINTS}')
      step_number += 1
      window_steps += 1
      if bar is not None:
        elapsed = time.perf_counter() - window_start
        bar.set_postfix(loss=f'{loss:.4f}', samples_per_s=(
            f'{samples_per_step * window_steps / max(elapsed, 1e-9):.0f}'))
        bar.update(1)
      if step_number % config.log_every == 0 or step_number == 1:
        elapsed = time.perf_counter() - window_start
        last = {k: float(v) for k, v in jax.device_get(metrics).items()}
        last['learning_rate'] = float(
            trainer.schedule(step_number - 1))
        last['samples_per_s'] = samples_per_step * window_steps / max(
            elapsed, 1e-9)
        log.write(step_number, 'train', last)
        window_start, window_steps = time.perf_counter(), 0
      final = step_number == trainer.num_steps
      if validate is not None and (step_number % config.eval_every == 0
                                   or final):
        summary = validate(state.ema_params)
        values = validation_lib.validation_values(summary)
        log.write(step_number, 'validation', values)
        best.save(step_number, metrics=values, args=ocp.args.Composite(
            ema=ocp.args.StandardSave(state.ema_params),
            metrics=ocp.args.JsonSave(values)))
        last.update({f'val_{k}': v for k, v in values.items()})
        if bar is not None:
          bar.write(f'step {step_number}: closed loop OR {values["OR"]:.1f} '
                    f'CR {values["CR"]:.1f} PR {values["PR"]:.1f} mAR '
                    f'{values["mAR"]:.1f} (%)')
      if step_number % config.checkpoint_every == 0 or final:
        save_state(checkpoints, step_number, state, loader.get_state())
  finally:
    if bar is not None:
      bar.close()
    log.close()
    checkpoints.wait_until_finished()
    best.wait_until_finished()
  return last

