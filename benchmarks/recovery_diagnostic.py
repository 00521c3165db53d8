"""Does a trained planner steer back from a drift? Measured on held-out logs.

    .venv/bin/python benchmarks/recovery_diagnostic.py \
        --checkpoint checkpoints/demo runs/demo_seed1 ... \
        [--data 'data_cache/suite/validation/validation.tfrecord*'] \
        [--num-scenarios 100] [--frames-per-scenario 2] [--draws 64]

Held-out observations: `--frames-per-scenario` frames of each of the first
`--num-scenarios` scenarios of `--data`, drawn by the training sample
builder (`cplanner_jax/train/samples.py`, the checkpoint's frame range,
perturbation off) with `--seed`: log-replay states, tokenized as in
training and in closed loop. Every checkpoint sees the same frames and the
same noise. Per checkpoint:

  (a) recovery: the SDC's pose at each frame is offset in its own frame,
      laterally by `LATERAL_OFFSETS` (m, left positive) and in heading by
      `YAW_OFFSETS` (rad), 0 being the control
      (`samples.offset_log_state`); the planner's policy, built as the
      evaluator builds it (`evaluation.load_learned_policy`: one-step
      consistency, DPM-Solver++ 10 steps for diffusion, the regression
      heads), plans from the offset state with the same noise at every
      offset. Reported: the executed step's dy (m, ego frame) and dyaw
      (rad) per offset, and the least-squares slope of dy against the
      lateral offset and of dyaw against the yaw offset (the mean of the
      per-observation slopes, which is the pooled least-squares slope since
      every observation has the same offsets; ± its standard error). A
      planner that corrects a drift has negative slopes. The expert's
      one-step way back (the step toward the next logged pose, clipped to
      the action ranges) is reported beside it as the reference.
  (b) the loss per noise level on the zero-offset samples, the encoder
      without dropout: consistency, the paper's recon L1 |f(a + t z, t) -
      a| in normalised units at each Karras boundary t_1 .. t_{N-1} (the
      levels 'recon' trains at, uniformly) and its mean over them (what the
      logged training loss estimates); diffusion, EDM's weighted L2 at
      sigma = the same boundaries; regression heads, their L1 (one level).
      `--loss-draws` noise draws per sample and level.
  (c) spread: `--draws` plans per zero-offset observation with independent
      noise; the std over draws of the executed step's position,
      sqrt(var dx + var dy) in metres per step (and of dyaw), averaged over
      observations. 0 for the deterministic regression heads.

Prints one table per part and writes benchmarks/results/
recovery_diagnostic.json (`--out`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import sys
import time

import jax
import jax.numpy as jnp
import ml_collections
import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._checkpoints import load_plan_step_policy  # noqa: E402
from benchmarks._results import write_results  # noqa: E402

from cplanner_jax import generative, tokenize  # noqa: E402
from cplanner_jax.data import datatypes, reader  # noqa: E402
from cplanner_jax.models import Planner  # noqa: E402
from cplanner_jax.models import actions as actions_lib  # noqa: E402
from cplanner_jax.models.planner import REGRESSION_KINDS  # noqa: E402
from cplanner_jax.planning import checkpoint as checkpoint_lib  # noqa: E402
from cplanner_jax.planning import policy as policy_lib  # noqa: E402
from cplanner_jax.train import dataset as dataset_lib  # noqa: E402
from cplanner_jax.train import samples as samples_lib  # noqa: E402
from cplanner_jax.train import trainer as trainer_lib  # noqa: E402

LATERAL_OFFSETS = (-1.0, -0.5, 0.0, 0.5, 1.0)  # m, to the ego's left
YAW_OFFSETS = (-0.05, 0.0, 0.05)  # rad, counter-clockwise
# (name, lateral offsets, yaw offsets): each kind varies one of the two.
OFFSET_KINDS = (('lateral', LATERAL_OFFSETS, (0.0,) * len(LATERAL_OFFSETS)),
                ('yaw', (0.0,) * len(YAW_OFFSETS), YAW_OFFSETS))
DX, DY, DYAW = 0, 1, 2


# -- the statistics (pure NumPy; tested without a checkpoint) --------------


def fit_slopes(offsets, values) -> dict:
  """Least-squares slope of `values [N, K]` against `offsets [K]`.

  Returns:
    {'slope': mean of the N per-observation slopes (= the pooled
    least-squares slope: every observation has the same offsets),
    'stderr': their standard error, 'negative_share': the share of
    observations whose slope is below 0, 'num': N}.
  """
  x = np.asarray(offsets, np.float64)
  v = np.asarray(values, np.float64)
  if v.ndim != 2 or v.shape[1] != x.shape[0]:
    raise ValueError(f'fit_slopes: values {v.shape} do not match '
                     f'{x.shape[0]} offsets')
  centred = x - x.mean()
  per_observation = (v - v.mean(axis=1, keepdims=True)) @ centred / (
      centred @ centred)
  n = per_observation.shape[0]
  stderr = (per_observation.std(ddof=1) / np.sqrt(n)) if n > 1 else np.nan
  return {'slope': float(per_observation.mean()), 'stderr': float(stderr),
          'negative_share': float(np.mean(per_observation < 0)), 'num': n}


def step_spread(steps) -> dict:
  """Spread of `steps [N, D, 3]` (D draws of a raw (dx, dy, dyaw) step per
  observation): the std over draws of the position, sqrt(var dx + var dy)
  (m per step), and of dyaw (rad per step), averaged over observations."""
  steps = np.asarray(steps, np.float64)
  if steps.ndim != 3 or steps.shape[-1] != actions_lib.ACTION_DIM:
    raise ValueError(f'step_spread: expected [N, draws, 3], got '
                     f'{steps.shape}')
  var = steps.var(axis=1)  # [N, 3]
  position = np.sqrt(var[:, DX] + var[:, DY])
  return {'position_m': float(position.mean()),
          'position_m_median': float(np.median(position)),
          'position_m_p90': float(np.quantile(position, 0.9)),
          'dx_m': float(np.sqrt(var[:, DX]).mean()),
          'dy_m': float(np.sqrt(var[:, DY]).mean()),
          'dyaw_rad': float(np.sqrt(var[:, DYAW]).mean()),
          'num': int(steps.shape[0])}


def recovery_summary(steps, expert) -> dict:
  """Per offset kind: the mean step per offset and the slopes.

  Args:
    steps: {kind: `[N, K, 3]`} the planner's raw steps at the kind's K
      offsets (`OFFSET_KINDS`).
    expert: {kind: `[N, K, 3]`} the expert's way back from the same states.
  """
  out = {}
  for name, lateral, yaw in OFFSET_KINDS:
    offsets = lateral if name == 'lateral' else yaw
    planner, reference = np.asarray(steps[name]), np.asarray(expert[name])
    out[name] = {
        'offsets': list(offsets),
        'mean_dx': planner[..., DX].mean(axis=0).tolist(),
        'mean_dy': planner[..., DY].mean(axis=0).tolist(),
        'mean_dyaw': planner[..., DYAW].mean(axis=0).tolist(),
        'expert_mean_dy': reference[..., DY].mean(axis=0).tolist(),
        'expert_mean_dyaw': reference[..., DYAW].mean(axis=0).tolist(),
        'dy_slope': fit_slopes(offsets, planner[..., DY]),
        'dyaw_slope': fit_slopes(offsets, planner[..., DYAW]),
        'expert_dy_slope': fit_slopes(offsets, reference[..., DY]),
        'expert_dyaw_slope': fit_slopes(offsets, reference[..., DYAW]),
    }
  return out


# -- the held-out observations ---------------------------------------------


def read_scenarios(spec: str, num: int, padding: datatypes.PaddingConfig
                   ) -> list[datatypes.Scenario]:
  scenarios = []
  for scenario in reader.read_scenarios(spec, padding=padding,
                                        skip_bad=True):
    scenarios.append(scenario)
    if len(scenarios) == num:
      break
  if not scenarios:
    raise FileNotFoundError(f'--data={spec!r}: no scenario was read')
  return scenarios


def checkpoint_drive(planner, gen, config: ml_collections.ConfigDict, params):
  """`drive(observation, rng) -> raw DeltaLocal action [3]`: the loaded
  checkpoint's policy with its own sampler steps and acceleration limit
  (`config.policy`; a config.json without the limit: off), as the
  trainer's aggregation drove it."""
  learned = policy_lib.make_policy(planner, gen, policy_lib.PolicyConfig(
      steps=int(config.policy.steps),
      max_accel=float(config.policy.get('max_accel', 0.0))))
  return lambda observation, rng: learned(params, observation, rng).data


def training_scenarios(scenarios, tokenizer: tokenize.TokenizerConfig
                       ) -> dataset_lib.TrainingScenario:
  """`TrainingScenario [S]`: what the train step reads, statics built for
  `tokenizer`."""
  examples = [dataset_lib.training_scenario(s, tokenizer) for s in scenarios]
  return jax.tree.map(lambda *leaves: np.stack(leaves), *examples)


def held_out_config(config: ml_collections.ConfigDict, planner,
                    frames: int) -> samples_lib.SampleConfig:
  """The checkpoint's sample config (its `data` section, with the loaded
  `planner`'s tokenizer and action space), `frames` a scenario, on the
  log: unperturbed and not aggregated."""
  return dataclasses.replace(
      trainer_lib.sample_config(config.data, planner.tokenizer,
                                planner.action_space),
      frames_per_scenario=frames,
      perturbation=samples_lib.PerturbationConfig(),
      aggregation=samples_lib.AggregationConfig())


def _chunks(size: int, chunk: int):
  for start in range(0, size, chunk):
    yield slice(start, min(start + chunk, size))


def _take(tree, index):
  return jax.tree.map(lambda a: a[index], tree)


# -- (a) recovery ----------------------------------------------------------


def make_offset_fn(policy, sample_config: samples_lib.SampleConfig,
                   lateral, yaw):
  """`fn(params, scenarios [C], frames [C, F], keys [C, F]) -> (planner
  steps [C, F, K, 3], expert steps [C, F, K, 3])` at the K offsets."""
  lateral = jnp.asarray(lateral, jnp.float32)
  yaw = jnp.asarray(yaw, jnp.float32)
  tokenizer = sample_config.tokenizer

  def one(params, scenario, frame, key):
    def at(lat, dyaw):
      state, expert = samples_lib.offset_log_state(
          scenario, frame, 0.0, lat, dyaw, sample_config)
      observation = tokenize.tokenize(state, scenario.static, tokenizer)
      batched = jax.tree.map(lambda a: a[None], observation)
      # The same key at every offset: the slopes see the offset, not noise.
      return policy(params, batched, key).data[0], expert
    return jax.vmap(at)(lateral, yaw)

  per_frame = jax.vmap(one, in_axes=(None, None, 0, 0))
  return jax.jit(jax.vmap(per_frame, in_axes=(None, 0, 0, 0)))


def recovery_steps(policy, params, scenarios, frames, keys, sample_config,
                   chunk: int):
  """{kind: `[S, F, K, 3]`} planner and expert steps (`OFFSET_KINDS`)."""
  planner, expert = {}, {}
  size = frames.shape[0]
  for name, lateral, yaw in OFFSET_KINDS:
    fn = make_offset_fn(policy, sample_config, lateral, yaw)
    parts = [jax.device_get(fn(params, _take(scenarios, s), frames[s],
                               keys[s])) for s in _chunks(size, chunk)]
    planner[name] = np.concatenate([p[0] for p in parts])
    expert[name] = np.concatenate([p[1] for p in parts])
  return planner, expert


# -- (b) loss per noise level ----------------------------------------------


def noise_levels(generative_config: generative.GenerativeConfig
                 ) -> np.ndarray:
  """t_1 .. t_{N-1}: the Karras boundaries 'recon' trains at."""
  schedule = generative_config.consistency.schedule
  return np.asarray(generative.karras_boundaries(schedule))[1:]


def make_level_loss_fn(planner: Planner,
                       generative_config: generative.GenerativeConfig):
  """`fn(params, observation [C], a [C, A], mask [C, A], levels [L], key)
  -> (sum of per-level losses [L], weight [L])` over `draws` noise draws
  (the key's leading axis): the planner kind's training loss at each
  fixed level (for the regression kinds every level is the same L1)."""
  kind = planner.kind

  def fn(params, observation, a, mask, levels, keys):
    encoding = planner.apply({'params': params}, observation, True,
                             method=Planner.encode)
    weight = jnp.sum(mask)
    if kind in REGRESSION_KINDS:
      prediction = planner.apply({'params': params}, encoding,
                                 method=Planner.regress)
      total = jnp.sum(jnp.abs(prediction - a) * mask)
      return (jnp.full(levels.shape, total * keys.shape[0]),
              jnp.full(levels.shape, weight * keys.shape[0]))

    def at_level(t, key):
      z = jax.random.normal(key, a.shape, jnp.float32)
      x = a + t * z
      sigma = jnp.full(a.shape[:-1], t)
      if kind == 'consistency':
        f = policy_lib.consistency_fn(planner, params, encoding,
                                      generative_config.consistency.schedule)
        # recon_loss's L1 at one t.
        err = jnp.abs(f(x, sigma) - a)
      else:
        edm = generative_config.edm
        denoise = policy_lib.denoiser_fn(planner, params, encoding, edm)
        sd = edm.sigma_data
        # edm_loss's weighted L2 at one sigma.
        err = (t ** 2 + sd ** 2) / (t * sd) ** 2 * (denoise(x, sigma) - a) ** 2
      return jnp.sum(err * mask)

    per_draw = jax.vmap(lambda key: jax.vmap(at_level)(
        levels, jax.random.split(key, levels.shape[0])))(keys)
    return per_draw.sum(axis=0), jnp.full(levels.shape,
                                          weight * keys.shape[0])

  return jax.jit(fn)


def level_losses(planner, generative_config, params, observations, targets,
                 masks, key, draws: int, chunk: int) -> dict:
  """Loss per noise level over `observations [N]` (normalised targets
  `[N, A]`, masks `[N, A]`)."""
  levels = noise_levels(generative_config)
  fn = make_level_loss_fn(planner, generative_config)
  total = np.zeros(levels.shape)
  weight = np.zeros(levels.shape)
  size = targets.shape[0]
  for i, s in enumerate(_chunks(size, chunk)):
    keys = jax.random.split(jax.random.fold_in(key, i), draws)
    t, w = jax.device_get(fn(params, _take(observations, s), targets[s],
                             masks[s], jnp.asarray(levels), keys))
    total += t
    weight += w
  loss = total / np.maximum(weight, 1.0)
  kind = planner.kind
  name = {'consistency': 'recon L1', 'diffusion': 'EDM weighted L2'}.get(
      kind, 'L1 regression')
  return {'loss': name, 'levels': levels.tolist(), 'per_level': loss.tolist(),
          'mean_over_levels': float(loss.mean())}


# -- (c) spread ------------------------------------------------------------


def make_spread_fn(policy, draws: int):
  """`fn(params, observation [C], keys [C]) -> steps [C, draws, 3]`."""

  def one(params, observation, key):
    batched = jax.tree.map(lambda a: a[None], observation)
    return jax.vmap(lambda k: policy(params, batched, k).data[0])(
        jax.random.split(key, draws))

  return jax.jit(jax.vmap(one, in_axes=(None, 0, 0)))


def spread_steps(policy, params, observations, keys, draws: int,
                 chunk: int) -> np.ndarray:
  fn = make_spread_fn(policy, draws)
  size = keys.shape[0]
  return np.concatenate([jax.device_get(fn(params, _take(observations, s),
                                           keys[s]))
                         for s in _chunks(size, chunk)])


# -- one checkpoint --------------------------------------------------------


def diagnose(path: str, scenarios: list, args) -> dict:
  planner, params, config = checkpoint_lib.load_planner(path, '--checkpoint')
  # A learned method's policy name is its planner kind.
  learned = load_plan_step_policy(planner.kind, path)
  sample_config = held_out_config(config, planner, args.frames_per_scenario)
  gen_config = checkpoint_lib.generative_config(config)
  batch = training_scenarios(scenarios, sample_config.tokenizer)
  key = jax.random.key(args.seed)
  k_frames, k_policy, k_loss, k_spread = jax.random.split(key, 4)
  samples = jax.jit(samples_lib.make_samples, static_argnums=2)(
      batch, k_frames, sample_config)
  frames = np.asarray(samples.frames)  # [S, F]
  valid = np.asarray(samples.mask[..., 0])  # [S, F]: a logged next step
  s, f = frames.shape
  policy_keys = jax.random.split(k_policy, s * f).reshape(s, f)

  start = time.time()
  planner_steps, expert_steps = recovery_steps(
      learned.policy, params, batch, frames, policy_keys, sample_config,
      args.chunk)
  keep = valid.reshape(-1)
  flat = lambda x: x.reshape((s * f,) + x.shape[2:])[keep]
  recovery = recovery_summary(
      {k: flat(v) for k, v in planner_steps.items()},
      {k: flat(v) for k, v in expert_steps.items()})
  recovery_s = time.time() - start

  start = time.time()
  observations = jax.tree.map(
      lambda a: np.asarray(a).reshape((s * f,) + a.shape[2:])[keep],
      samples.observation)
  targets = np.asarray(actions_lib.flatten(samples.targets)).reshape(
      s * f, -1)[keep]
  masks = np.repeat(np.asarray(samples.mask), actions_lib.ACTION_DIM,
                    axis=-1).reshape(s * f, -1)[keep].astype(np.float32)
  losses = level_losses(planner, gen_config, params, observations, targets,
                        masks, k_loss, args.loss_draws, args.chunk * f)
  loss_s = time.time() - start

  start = time.time()
  spread = step_spread(spread_steps(
      learned.policy, params, observations,
      jax.random.split(k_spread, targets.shape[0]), args.draws,
      args.chunk * f))
  spread_s = time.time() - start
  # The evaluator's default sampler (`load_learned_policy`, steps None).
  steps = {'consistency': 1, 'diffusion': 10}.get(planner.kind, 0)
  return {'checkpoint': path, 'kind': planner.kind,
          'train_seed': int(config.seed),
          'train_path': str(config.data.train_path),
          'sampler_steps': steps, 'num_observations': int(keep.sum()),
          'recovery': recovery, 'loss_per_level': losses, 'spread': spread,
          'seconds': {'recovery': round(recovery_s, 1),
                      'loss': round(loss_s, 1),
                      'spread': round(spread_s, 1)}}


# -- tables ----------------------------------------------------------------


def _label(result: dict) -> str:
  return f"{result['checkpoint']} ({result['kind']}, seed {result['train_seed']})"


# A slope below this share of the expert's (in size) is no reaction.
MIN_REACTION = 0.05


def reaction(fit: dict, expert: dict) -> str:
  """'steers back' / 'drifts on' where the slope is more than two standard
  errors below / above 0 and at least `MIN_REACTION` of the expert's in
  size, else 'none'."""
  if abs(fit['slope']) < MIN_REACTION * abs(expert['slope']):
    return 'none'
  if fit['slope'] < -2 * fit['stderr']:
    return 'steers back'
  if fit['slope'] > 2 * fit['stderr']:
    return 'drifts on'
  return 'none'


def _ratio(fit: dict, expert: dict) -> str:
  return f"{fit['slope'] / expert['slope']:.2f}" if expert['slope'] else '-'


def _pm(fit: dict, digits: int = 3) -> str:
  return f"{fit['slope']:+.{digits}f} ± {fit['stderr']:.{digits}f}"


def recovery_tables(results: list[dict]) -> str:
  lines = ['(a) recovery: mean executed step at each offset of the held-out '
           'log state (ego frame)', '',
           '| checkpoint | offset | dx m | dy m | dyaw rad | expert dy m | '
           'expert dyaw rad |', '|---|---|---|---|---|---|---|']
  for r in results:
    for name, _, _ in OFFSET_KINDS:
      rec = r['recovery'][name]
      unit = 'm' if name == 'lateral' else 'rad'
      for i, offset in enumerate(rec['offsets']):
        lines.append(
            f"| {_label(r)} | {name} {offset:+g} {unit} | "
            f"{rec['mean_dx'][i]:.3f} | {rec['mean_dy'][i]:+.4f} | "
            f"{rec['mean_dyaw'][i]:+.4f} | {rec['expert_mean_dy'][i]:+.4f} | "
            f"{rec['expert_mean_dyaw'][i]:+.4f} |")
  lines += ['', 'slopes (least squares over the offsets, ± standard error; '
            'negative = steers back; x expert = the slope over the '
            "expert's; neg. = share of observations with a negative slope; "
            f'a reaction needs 2 standard errors and {MIN_REACTION:g} x the '
            "expert's slope)",
            '', '| checkpoint | dy / lateral | x expert | neg. | dyaw / yaw | '
            'x expert | neg. | dyaw / lateral (rad/m) | dy / yaw (m/rad) | '
            'lateral | yaw |', '|---|---|---|---|---|---|---|---|---|---|---|']
  for r in results:
    lat, yaw = r['recovery']['lateral'], r['recovery']['yaw']
    lines.append(
        f"| {_label(r)} | {_pm(lat['dy_slope'])} | "
        f"{_ratio(lat['dy_slope'], lat['expert_dy_slope'])} | "
        f"{lat['dy_slope']['negative_share']:.2f} | {_pm(yaw['dyaw_slope'])} | "
        f"{_ratio(yaw['dyaw_slope'], yaw['expert_dyaw_slope'])} | "
        f"{yaw['dyaw_slope']['negative_share']:.2f} | "
        f"{_pm(lat['dyaw_slope'], 4)} | {_pm(yaw['dy_slope'])} | "
        f"{reaction(lat['dy_slope'], lat['expert_dy_slope'])} | "
        f"{reaction(yaw['dyaw_slope'], yaw['expert_dyaw_slope'])} |")
  return '\n'.join(lines)


def loss_table(results: list[dict]) -> str:
  lines = ['(b) held-out loss per noise level (normalised units; '
           'consistency: recon L1, diffusion: EDM weighted L2, regression: '
           'L1 at every level)', '',
           '| t (= sigma) | ' + ' | '.join(_label(r) for r in results) + ' |',
           '|---|' + '---|' * len(results)]
  levels = results[0]['loss_per_level']['levels']
  for i, t in enumerate(levels):
    cells = []
    for r in results:
      row = r['loss_per_level']
      same = np.allclose(row['levels'], levels)
      cells.append(f"{row['per_level'][i]:.4f}" if same else '-')
    lines.append(f'| {t:.4g} | ' + ' | '.join(cells) + ' |')
  lines.append('| mean over levels | ' + ' | '.join(
      f"{r['loss_per_level']['mean_over_levels']:.4f}" for r in results) +
               ' |')
  return '\n'.join(lines)


def spread_table(results: list[dict], draws: int) -> str:
  lines = [f'(c) spread of the executed step over {draws} noise draws per '
           'zero-offset observation (std over draws, averaged over '
           'observations)', '',
           '| checkpoint | sampler | position m/step (mean) | median | p90 | '
           'dx m | dy m | dyaw rad |', '|---|---|---|---|---|---|---|---|']
  for r in results:
    sp = r['spread']
    sampler = {'consistency': f"{r['sampler_steps']}-step consistency",
               'diffusion': 'DPM-Solver++ 10'}.get(r['kind'], 'deterministic')
    lines.append(f"| {_label(r)} | {sampler} | {sp['position_m']:.4f} | "
                 f"{sp['position_m_median']:.4f} | {sp['position_m_p90']:.4f}"
                 f" | {sp['dx_m']:.4f} | {sp['dy_m']:.4f} | "
                 f"{sp['dyaw_rad']:.5f} |")
  return '\n'.join(lines)


def print_tables(results: list[dict], draws: int) -> None:
  print()
  print(recovery_tables(results))
  print()
  print(loss_table(results))
  print()
  print(spread_table(results, draws))


def main():
  parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
  source = parser.add_mutually_exclusive_group(required=True)
  source.add_argument('--checkpoint', nargs='+',
                      help='training workdirs (or copies: config.json plus '
                      'best/ or checkpoints/)')
  source.add_argument('--tables-from', nargs='+', metavar='JSON',
                      help="print the tables of earlier runs' JSON files "
                      '(their results side by side) and write nothing')
  parser.add_argument('--data', default=(
      'data_cache/suite/validation/validation.tfrecord*'),
      help='held-out scenarios: a file, glob or path@N')
  parser.add_argument('--num-scenarios', type=int, default=100)
  parser.add_argument('--frames-per-scenario', type=int, default=2)
  parser.add_argument('--draws', type=int, default=64,
                      help='noise draws per observation for the spread')
  parser.add_argument('--loss-draws', type=int, default=4,
                      help='noise draws per sample and level for the loss')
  parser.add_argument('--seed', type=int, default=0,
                      help='frames and noise (the same for every checkpoint)')
  parser.add_argument('--chunk', type=int, default=10,
                      help='scenarios per jitted call (memory)')
  parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                           'recovery_diagnostic.json'))
  args = parser.parse_args()
  for name in ('num_scenarios', 'frames_per_scenario', 'draws',
               'loss_draws', 'chunk'):
    if getattr(args, name) < 1:
      parser.error(f'--{name.replace("_", "-")} must be >= 1')
  if args.tables_from:
    runs = [json.loads(pathlib.Path(p).read_text()) for p in args.tables_from]
    print_tables([r for run in runs for r in run['results']],
                 runs[0]['draws'])
    return
  padding = datatypes.PaddingConfig()
  scenarios = read_scenarios(args.data, args.num_scenarios, padding)
  print(f'{len(scenarios)} held-out scenarios from {args.data}', flush=True)
  results = []
  for path in args.checkpoint:
    start = time.time()
    results.append(diagnose(path, scenarios, args))
    print(f'{path}: {time.time() - start:.0f} s '
          f"{results[-1]['seconds']}", flush=True)
  print_tables(results, args.draws)
  print(f'\n{len(scenarios)} scenarios x {args.frames_per_scenario} frames '
        f'(seed {args.seed}) of {args.data}; jax {jax.__version__}; '
        f'{os.cpu_count()} CPU cores (shared)')
  write_results(args.out, {
      'data': args.data, 'num_scenarios': len(scenarios),
      'frames_per_scenario': args.frames_per_scenario, 'draws': args.draws,
      'loss_draws': args.loss_draws, 'seed': args.seed,
      'lateral_offsets': LATERAL_OFFSETS, 'yaw_offsets': YAW_OFFSETS,
      'jax': jax.__version__, 'cpu_count': os.cpu_count(),
      'results': results})


if __name__ == '__main__':
  main()
