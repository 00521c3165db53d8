"""Training samples off the log: perturbed and aggregated states are ones
the ego's dynamics reach, their labels return to the log without a jump,
and with both off the samples are today's log replay."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from cplanner_jax import tokenize
from cplanner_jax.data import datatypes
from cplanner_jax.models import actions as actions_lib
from cplanner_jax.scenarios import generate
from cplanner_jax.sim.dynamics import DeltaLocal
from cplanner_jax.train import dataset as dataset_lib
from cplanner_jax.train import samples as samples_lib

SPACE = actions_lib.ActionSpace()
# Float slack of a DeltaLocal step recovered from float32 poses.
STEP_ATOL = 1e-4


@pytest.fixture(scope='module')
def batch():
  """Two generated training scenarios (suite bytes are fixed), stacked."""
  config = generate.load_config()
  tokenizer = tokenize.TokenizerConfig()
  scenarios = [generate.generate_one(family, 'train', 0, i, config)[0]
               for i, family in enumerate(('cruise', 'lead_brake'))]
  stored = [dataset_lib.training_scenario(s, tokenizer) for s in scenarios]
  return jax.tree.map(lambda *a: np.stack(a), *stored)


def _scenario(batch, b):
  return jax.tree.map(lambda a: a[b], batch)


def _sdc_log(scenario):
  sdc = int(np.argmax(np.asarray(scenario.object_metadata.is_sdc)))
  return jax.tree.map(lambda a: np.asarray(a)[sdc],
                      scenario.log_trajectory), sdc


def _offset(ego, log_sdc, t):
  """(longitudinal, lateral, yaw) of `ego` from the log at t, log frame."""
  c, s = np.cos(log_sdc.yaw[t]), np.sin(log_sdc.yaw[t])
  dx, dy = ego.x - log_sdc.x[t], ego.y - log_sdc.y[t]
  dyaw = float(datatypes.wrap_yaw(ego.yaw - log_sdc.yaw[t]))
  return np.array([c * dx + s * dy, -s * dx + c * dy, dyaw])


def _steps_of(trajectory, first, last):
  """Raw DeltaLocal steps `[last - first, 3]` between consecutive frames
  of one object's `trajectory` (fields `[T]`)."""
  frames = lambda a, b: jax.tree.map(lambda x: np.asarray(x)[a:b],
                                     trajectory)
  return np.asarray(DeltaLocal().inverse(frames(first, last),
                                         frames(first + 1, last + 1)).data)


def _within_ranges(steps, space=SPACE):
  low, high = np.asarray(space.low), np.asarray(space.high)
  return np.all(steps >= low - STEP_ATOL) and np.all(steps <= high +
                                                      STEP_ATOL)


def test_with_both_off_the_samples_are_todays(batch):
  """The values the log-replay sampler gave before perturbation and
  aggregation existed (suite 2.2.0, key 3, 3 frames each)."""
  config = samples_lib.SampleConfig(frames_per_scenario=3)
  samples = jax.jit(samples_lib.make_samples, static_argnums=2)(
      batch, jax.random.PRNGKey(3), config)
  np.testing.assert_array_equal(samples.frames, [[50, 49, 47], [58, 43, 66]])
  np.testing.assert_allclose(
      np.asarray(samples.targets).sum(axis=(-1, -2)),
      [[-0.669276773929596, -0.669347882270813, -0.6695611476898193],
       [-0.694075345993042, -0.5957619547843933, -0.7280924916267395]],
      rtol=1e-6)
  np.testing.assert_allclose(np.abs(samples.observation.tokens).sum(),
                             563.477783203125, rtol=1e-6)
  np.testing.assert_allclose(np.abs(samples.observation.route).sum(),
                             36.55015563964844, rtol=1e-6)
  assert not np.any(samples.perturbed) and not np.any(samples.aggregated)


def _perturbed_states(batch, config, count=8):
  """(scenario index, frame drawn, state) of `count` perturbations."""
  out = []
  fn = jax.jit(samples_lib._perturbed_state, static_argnums=3)
  for b in range(2):
    scenario = _scenario(batch, b)
    for k in range(count // 2):
      t0 = 20 + 9 * k
      state = fn(scenario, jnp.int32(t0), jax.random.PRNGKey(10 * b + k),
                 config)
      out.append((b, t0, state))
  return out


def test_perturbed_poses_are_reached_by_the_egos_dynamics(batch):
  config = samples_lib.SampleConfig(
      perturbation=samples_lib.PerturbationConfig(probability=1.0))
  m = config.perturbation.drift_steps
  moved = 0
  for b, t0, state in _perturbed_states(batch, config):
    log_sdc, sdc = _sdc_log(_scenario(batch, b))
    t = int(state.timestep)
    assert t0 <= t <= t0 + config.perturbation.max_correction_steps
    ego_track = jax.tree.map(lambda a: np.asarray(a)[sdc],
                             state.sim_trajectory)
    # Every step from the log's pose m frames before t0 to the sample is a
    # DeltaLocal step inside the action ranges: no teleport.
    np.testing.assert_allclose(
        [ego_track.x[t0 - m], ego_track.y[t0 - m]],
        [log_sdc.x[t0 - m], log_sdc.y[t0 - m]], atol=1e-4)
    steps = _steps_of(ego_track, t0 - m, t)
    assert _within_ranges(steps), steps
    # Its velocity is the displacement of its last step, as in closed loop.
    last = steps[-1]
    speed = np.hypot(ego_track.vel_x[t], ego_track.vel_y[t])
    np.testing.assert_allclose(speed, np.hypot(last[0], last[1]) / 0.1,
                               rtol=1e-3, atol=1e-3)
    offset = _offset(jax.tree.map(lambda a: a[t], ego_track), log_sdc, t)
    moved += np.hypot(offset[0], offset[1]) > 0.05
  assert moved >= 6  # the drift does leave the log


def test_correction_labels_return_to_the_log_smoothly(batch):
  """Chained labels from perturbed poses: every step within the action
  ranges, the offset from the log never grows, its first step removes about
  1 / correction_steps of it (no jump), and within 4 x correction_steps
  steps it is below 5 % of where it started."""
  base = samples_lib.SampleConfig(
      perturbation=samples_lib.PerturbationConfig(probability=1.0,
                                                  max_correction_steps=0))
  r = base.correction_steps
  horizon = 4 * r
  space = dataclasses.replace(SPACE, horizon=horizon)
  label = jax.jit(samples_lib.correction_targets, static_argnums=(3, 4))
  checked = 0
  for b, t0, state in _perturbed_states(batch, base):
    scenario = _scenario(batch, b)
    log_sdc, sdc = _sdc_log(scenario)
    if t0 + horizon + 1 >= log_sdc.x.shape[0] or not log_sdc.valid[
        t0:t0 + horizon + 1].all():
      continue
    ego = jax.tree.map(lambda a: a[sdc, t0], state.sim_trajectory)
    steps = np.asarray(label(ego, _sdc_log_jnp(scenario), t0, space, r))
    assert _within_ranges(steps), steps
    offsets = [_offset(ego, log_sdc, t0)]
    for k in range(horizon):
      ego = DeltaLocal().forward(
          samples_lib.dynamics_base.Action.create(steps[k]), ego)
      offsets.append(_offset(ego, log_sdc, t0 + k + 1))
    size = np.array([np.hypot(o[0], o[1]) + 5.0 * abs(o[2])
                     for o in offsets])
    assert size[0] > 0.05
    assert np.all(np.diff(size) <= 1e-3), size
    assert size[1] >= (1.0 - 1.5 / r) * size[0], size[:3]
    assert size[-1] <= 0.05 * size[0] + 1e-3, size
    checked += 1
  assert checked >= 4


def test_a_stall_starts_at_rest_behind_the_log_and_is_pulled_on(batch):
  """A stalled drift holds the ego's pose while its log drives on: the
  sample (no correction steps) is at rest at the log's pose m frames
  earlier, and its label moves it forward along the log."""
  config = samples_lib.SampleConfig(
      perturbation=samples_lib.PerturbationConfig(
          probability=1.0, stall_probability=1.0, max_correction_steps=0))
  m = config.perturbation.drift_steps
  label = jax.jit(samples_lib.correction_targets, static_argnums=(3, 4))
  pulled = 0
  for b, t0, state in _perturbed_states(batch, config):
    scenario = _scenario(batch, b)
    log_sdc, sdc = _sdc_log(scenario)
    assert int(state.timestep) == t0
    ego = jax.tree.map(lambda a: a[sdc, t0], state.sim_trajectory)
    np.testing.assert_allclose([ego.x, ego.y, ego.yaw],
                               [log_sdc.x[t0 - m], log_sdc.y[t0 - m],
                                log_sdc.yaw[t0 - m]], atol=1e-4)
    assert np.hypot(ego.vel_x, ego.vel_y) < 1e-3
    logged_ahead = np.hypot(log_sdc.x[t0] - log_sdc.x[t0 - m],
                            log_sdc.y[t0] - log_sdc.y[t0 - m])
    step = np.asarray(label(ego, _sdc_log_jnp(scenario), t0, SPACE,
                            config.correction_steps))[0]
    assert _within_ranges(step[None]), step
    if logged_ahead > 0.5:  # the log moved on: the label goes after it
      assert step[0] > 0.05, (step, logged_ahead)
      pulled += 1
  assert pulled >= 4


def test_no_stalls_leave_the_perturbation_as_it_was(batch):
  """stall_probability 0 reaches the pose the perturbation reached before
  the option existed (values from the commit before it: scenario 0, frame
  30, key 4), and stall_probability 1 does not."""
  scenario = _scenario(batch, 0)
  sdc = int(np.argmax(np.asarray(scenario.object_metadata.is_sdc)))
  fn = jax.jit(samples_lib._perturbed_state, static_argnums=3)

  def pose(stall_probability):
    config = samples_lib.SampleConfig(
        perturbation=samples_lib.PerturbationConfig(
            probability=1.0, stall_probability=stall_probability))
    state = fn(scenario, jnp.int32(30), jax.random.PRNGKey(4), config)
    t = int(state.timestep)
    return t, [float(np.asarray(getattr(state.sim_trajectory, f))[sdc, t])
               for f in ('x', 'y', 'yaw')]

  t, before = pose(0.0)
  assert t == 35
  np.testing.assert_allclose(
      before, [2248.91650390625, 2199.301025390625, -0.6867907047271729],
      rtol=1e-6)
  assert not np.allclose(pose(1.0)[1], before, atol=1e-3)


def _sdc_log_jnp(scenario):
  sdc = jnp.argmax(scenario.object_metadata.is_sdc)
  return jax.tree.map(lambda a: jnp.asarray(a)[sdc], scenario.log_trajectory)


def test_perturbed_samples_are_labelled_with_the_correction(batch):
  config = samples_lib.SampleConfig(
      frames_per_scenario=4,
      perturbation=samples_lib.PerturbationConfig(probability=1.0))
  samples = jax.jit(samples_lib.make_samples, static_argnums=2)(
      batch, jax.random.PRNGKey(0), config)
  assert np.all(samples.perturbed)
  log_cfg = samples_lib.SampleConfig(frames_per_scenario=4)
  plain = jax.jit(samples_lib.make_samples, static_argnums=2)(
      batch, jax.random.PRNGKey(0), log_cfg)
  # Off the log the labels differ from the log's steps.
  assert np.abs(np.asarray(samples.targets) -
                np.asarray(plain.targets)).max() > 0.01


def _constant_rollout_labels(ego, step, num_steps, scenario, t, config):
  """(the expert's correction [H, 3], its normalised labels) at the pose a
  policy of constant `step` reaches from `ego` in `num_steps` steps."""
  for _ in range(num_steps):
    ego = DeltaLocal().forward(samples_lib.dynamics_base.Action.create(step),
                               ego)
  expected = samples_lib.correction_targets(
      ego, _sdc_log_jnp(scenario), t, SPACE, config.correction_steps)
  return expected, actions_lib.normalize(expected, SPACE, clip=True)


def test_aggregated_states_are_the_policys_and_labelled_back(batch):
  """A policy that drifts left at a constant step: the sample is the state
  its own steps reached from the log, labelled with the expert's
  correction from there."""
  drift = jnp.array([1.0, 0.2, 0.03])
  seen = []

  def policy(observation, rng):
    del rng
    # It reads its observation (the rollout tokenizes in the graph).
    seen.append(observation.tokens.shape)
    return drift + 0.0 * observation.tokens.sum()

  config = samples_lib.SampleConfig(
      frames_per_scenario=3,
      aggregation=samples_lib.AggregationConfig(frames=2, rollout_steps=4))
  samples = jax.jit(samples_lib.make_samples, static_argnums=(2, 3))(
      batch, jax.random.PRNGKey(5), config, policy)
  assert seen
  np.testing.assert_array_equal(samples.aggregated[:, :2], True)
  np.testing.assert_array_equal(samples.aggregated[:, 2], False)
  m = config.aggregation.rollout_steps
  for b in range(2):
    scenario = _scenario(batch, b)
    log_sdc, sdc = _sdc_log(scenario)
    for f in range(2):
      t = int(samples.frames[b, f])
      ego = jax.tree.map(lambda a: jnp.asarray(a[t - m]), log_sdc)
      expected, labels = _constant_rollout_labels(ego, drift, m, scenario, t,
                                                  config)
      np.testing.assert_allclose(samples.targets[b, f], labels, atol=1e-4)
      # The policy's drift left the log: the label steers back (right).
      assert float(expected[0, 1]) < float(
          actions_lib.expert_action_targets(
              scenario.log_trajectory, sdc, t, 1)[0][0, 1])


@pytest.mark.parametrize('aggregated', [False, True])
def test_residual_labels_decode_with_the_observed_speed(batch, aggregated):
  """Under `action.residual` every label (log replay, or a state a policy
  reached) is the same step as the absolute label, relative to the speed
  the sample's own observation shows; and it differs from the absolute
  encoding (the speed is not 0 in these scenes)."""
  drift = jnp.array([1.0, 0.2, 0.03])
  policy = lambda observation, rng: drift + 0.0 * observation.tokens.sum()
  aggregation = samples_lib.AggregationConfig(frames=2 if aggregated else 0,
                                              rollout_steps=4)
  residual = dataclasses.replace(SPACE, residual=True)
  make = jax.jit(samples_lib.make_samples, static_argnums=(2, 3))
  encoded = {}
  for space in (SPACE, residual):
    config = samples_lib.SampleConfig(frames_per_scenario=3,
                                      action_space=space,
                                      aggregation=aggregation)
    encoded[space.residual] = make(batch, jax.random.PRNGKey(5), config,
                                   policy if aggregated else None)
  samples = encoded[True]
  np.testing.assert_array_equal(samples.frames, encoded[False].frames)
  speed = tokenize.ego_speed(samples.observation, tokenize.TokenizerConfig())
  assert float(speed.min()) > 1.0
  decoded = actions_lib.denormalize(samples.targets, residual,
                                    ego_speed=speed[..., None])
  absolute = actions_lib.denormalize(encoded[False].targets, SPACE)
  np.testing.assert_allclose(decoded, absolute, atol=1e-4)
  assert np.abs(np.asarray(samples.targets[..., 0]) -
                np.asarray(encoded[False].targets[..., 0])).min() > 0.05


def test_perturbation_applies_only_to_frames_beyond_the_aggregated(batch):
  """The default recipe's shape (one frame per scenario, aggregated):
  perturbation, even at probability 1, draws no sample; with a second frame
  that one is perturbed."""
  policy = lambda observation, rng: jnp.array([1.0, 0.0, 0.0]) + (
      0.0 * observation.tokens.sum())
  make = jax.jit(samples_lib.make_samples, static_argnums=(2, 3))
  always = samples_lib.PerturbationConfig(probability=1.0)
  one = samples_lib.SampleConfig(
      frames_per_scenario=1, perturbation=always,
      aggregation=samples_lib.AggregationConfig(frames=1))
  samples = make(batch, jax.random.PRNGKey(2), one, policy)
  assert np.all(samples.aggregated) and not np.any(samples.perturbed)
  two = dataclasses.replace(one, frames_per_scenario=2)
  samples = make(batch, jax.random.PRNGKey(2), two, policy)
  np.testing.assert_array_equal(samples.aggregated[:, 0], True)
  np.testing.assert_array_equal(samples.perturbed[:, 0], False)
  np.testing.assert_array_equal(samples.perturbed[:, 1], True)


def test_perturbed_starts_drift_where_the_policy_starts(batch):
  """With `perturbed_starts` (probability 1), each aggregated sample is the
  state the policy reaches from the drifted pose, not from the log, and is
  labelled with the expert's correction from there."""
  step = jnp.array([1.0, 0.0, 0.0])
  policy = lambda observation, rng: step + 0.0 * observation.tokens.sum()
  make = jax.jit(samples_lib.make_samples, static_argnums=(2, 3))
  m = 4
  config = samples_lib.SampleConfig(
      frames_per_scenario=1,
      perturbation=samples_lib.PerturbationConfig(probability=1.0),
      aggregation=samples_lib.AggregationConfig(
          frames=1, rollout_steps=m, perturbed_starts=True))
  samples = make(batch, jax.random.PRNGKey(6), config, policy)
  assert np.all(samples.aggregated) and np.all(samples.perturbed)
  from_log = make(batch, jax.random.PRNGKey(6), dataclasses.replace(
      config, aggregation=dataclasses.replace(config.aggregation,
                                              perturbed_starts=False)),
                  policy)
  np.testing.assert_array_equal(samples.frames, from_log.frames)
  assert not np.any(from_log.perturbed)
  drift = jax.jit(samples_lib._drifted_state, static_argnums=3)
  for b in range(2):
    scenario = _scenario(batch, b)
    _, sdc = _sdc_log(scenario)
    t = int(samples.frames[b, 0])
    # The sample's key, as make_samples splits it (scenario, then frame).
    key = jax.random.split(jax.random.PRNGKey(6), 2)[b]
    sample_key = jax.random.split(jax.random.split(key)[1], 1)[0]
    k_drift = jax.random.split(jax.random.fold_in(sample_key, 1))[1]
    start = drift(scenario, jnp.int32(t - m), k_drift, config)
    ego = jax.tree.map(lambda a: jnp.asarray(a)[sdc, t - m],
                       start.sim_trajectory)
    _, labels = _constant_rollout_labels(ego, step, m, scenario, t, config)
    np.testing.assert_allclose(samples.targets[b, 0], labels, atol=1e-4)
    # The drift moved the start: the labels are not those of the rollout
    # from the log.
    assert np.abs(np.asarray(samples.targets[b]) -
                  np.asarray(from_log.targets[b])).max() > 1e-3


def test_max_accel_keeps_the_labels_within_reach_of_the_egos_speed(batch):
  """An ego at rest behind a log that drives on: without the limit the
  first label steps at the log's pace; with `max_accel` it moves off at
  most max_accel dt^2, and every later step changes dx by at most that."""
  scenario = _scenario(batch, 0)
  log_sdc, _ = _sdc_log(scenario)
  t = 40
  ego = jax.tree.map(lambda a: jnp.asarray(a[t]), log_sdc)
  ego = ego.replace(vel_x=jnp.float32(0.0), vel_y=jnp.float32(0.0))
  space = dataclasses.replace(SPACE, horizon=5)
  label = jax.jit(samples_lib.correction_targets, static_argnums=(3, 4, 5))
  free = np.asarray(label(ego, _sdc_log_jnp(scenario), t, space, 10, 0.0))
  limited = np.asarray(label(ego, _sdc_log_jnp(scenario), t, space, 10,
                             4.0))
  reach = 4.0 * 0.1 * 0.1
  assert free[0, 0] > 2 * reach  # the log moves: the free label jumps
  assert 0 < limited[0, 0] <= reach + 1e-6
  assert np.all(np.abs(np.diff(limited[:, 0])) <= reach + 1e-5)


def test_aggregation_needs_a_policy(batch):
  config = samples_lib.SampleConfig(
      frames_per_scenario=2,
      aggregation=samples_lib.AggregationConfig(frames=1))
  with pytest.raises(ValueError, match='aggregation.frames'):
    samples_lib.make_samples(batch, jax.random.PRNGKey(0), config)


@pytest.mark.parametrize('changes, field', [
    (dict(perturbation=samples_lib.PerturbationConfig(probability=0.5,
                                                      drift_steps=11)),
     'drift_steps'),
    (dict(aggregation=samples_lib.AggregationConfig(frames=3)),
     'aggregation.frames'),
    (dict(aggregation=samples_lib.AggregationConfig(frames=1,
                                                    rollout_steps=12)),
     'rollout_steps'),
    (dict(correction_steps=0), 'correction_steps'),
    (dict(correction_max_accel=-1.0), 'correction_max_accel'),
    (dict(aggregation=samples_lib.AggregationConfig(
        frames=1, perturbed_starts=True)), 'perturbation.probability'),
    (dict(perturbation=samples_lib.PerturbationConfig(probability=0.5),
          aggregation=samples_lib.AggregationConfig(
              frames=1, rollout_steps=6, perturbed_starts=True)),
     'rollout_steps . data.perturbation.drift_steps'),
])
def test_bad_sample_configs_name_the_field(changes, field):
  with pytest.raises(ValueError, match=field):
    samples_lib.SampleConfig(frames_per_scenario=2, **changes)


@pytest.mark.slow
@pytest.mark.parametrize('kind', ['consistency', 'diffusion'])
def test_the_trainer_aggregates_with_its_own_policy(batch, tmp_path, kind):
  """The jitted step rolls the planner being trained out (EMA weights,
  its own sampler: one step, or DPM-Solver for diffusion) for the
  aggregated frames, and trains on them."""
  from cplanner_jax import sharding  # pylint: disable=g-import-not-at-top
  from cplanner_jax.train import trainer as trainer_lib  # pylint: disable=g-import-not-at-top
  from tests.train import train_helpers  # pylint: disable=g-import-not-at-top
  config = train_helpers.tiny_config(str(tmp_path / 'none*'),
                                     str(tmp_path / 'tfds'), kind)
  config.batch_size = 2
  config.validation.num_scenarios = 0
  config.data.aggregation.frames = 1
  config.data.aggregation.rollout_steps = 2
  trainer = trainer_lib.Trainer(config, tmp_path / 'workdir')
  assert trainer.samples.aggregation.frames == 1
  state = sharding.replicate(trainer.init_state(), trainer.mesh)
  batch = jax.tree.map(np.asarray, batch)
  state, metrics = trainer.step_fn(state, trainer.global_batch(batch), None)
  assert bool(metrics['finite'])
  assert int(state.step) == 1


def _with_sdc_standing_from(batch, b, first):
  """`batch` with scenario b's SDC log held at its frame-`first` pose from
  then on (a car that stops and waits)."""
  sdc = int(np.argmax(np.asarray(batch.object_metadata.is_sdc[b])))
  log = batch.log_trajectory
  fields = {}
  for name in ('x', 'y', 'yaw'):
    values = np.array(getattr(log, name))
    values[b, sdc, first:] = values[b, sdc, first]
    fields[name] = values
  for name in ('vel_x', 'vel_y'):
    values = np.array(getattr(log, name))
    values[b, sdc, first:] = 0.0
    fields[name] = values
  return batch.replace(log_trajectory=log.replace(**fields))


def test_at_rest_weight_weights_the_samples_whose_log_is_at_rest(batch):
  """Weight 3 exactly at the frames whose next logged SDC step is below
  AT_REST_STEP (from the log's own poses), 1 elsewhere and by default."""
  batch = _with_sdc_standing_from(batch, 0, 40)
  config = samples_lib.SampleConfig(frames_per_scenario=60)
  make = jax.jit(samples_lib.make_samples, static_argnums=2)
  plain = make(batch, jax.random.PRNGKey(2), config)
  np.testing.assert_array_equal(plain.weight, 1.0)
  weighted = make(batch, jax.random.PRNGKey(2),
                  dataclasses.replace(config, at_rest_weight=3.0))
  np.testing.assert_array_equal(weighted.frames, plain.frames)
  np.testing.assert_array_equal(weighted.targets, plain.targets)
  expected = np.ones(plain.frames.shape)
  for b in range(2):
    log_sdc, _ = _sdc_log(_scenario(batch, b))
    steps = _steps_of(log_sdc, 0, datatypes.NUM_FRAMES - 1)
    for f, t in enumerate(np.asarray(plain.frames[b])):
      if steps[t, 0] < samples_lib.AT_REST_STEP:
        expected[b, f] = 3.0
  np.testing.assert_array_equal(weighted.weight, expected)
  # Both kinds of frame are among the drawn ones.
  assert 0 < np.sum(expected == 3.0) < expected.size
  with pytest.raises(ValueError, match='at_rest_weight'):
    samples_lib.SampleConfig(at_rest_weight=0.0)
