"""Environment: reset / step semantics, rollouts as one scan, metrics
stacking, the vmap-with-closures pattern, and the real scenario."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import sim_helpers
from cplanner_jax.data import datatypes
from cplanner_jax.data import reader
from cplanner_jax.sim import agents, dynamics, env
from cplanner_jax.sim.config import SimConfig, sim_config_from

NUM_OBJECTS = 8


def _scenario(seed=0, sdc=2):
  # Objects 5 and 6 appear at frame 20 and vanish at frame 60; 7 is padding.
  sc = sim_helpers.random_scenario(NUM_OBJECTS, seed, sdc=sdc, num_invalid=1)
  valid = np.asarray(sc.log_trajectory.valid).copy()
  valid[5:7, :20] = False
  valid[5:7, 60:] = False
  log = sc.log_trajectory
  fill = lambda a: np.where(valid, a, -1).astype(a.dtype)
  log = log.replace(x=fill(log.x), y=fill(log.y), z=fill(log.z),
                    vel_x=fill(log.vel_x), vel_y=fill(log.vel_y),
                    yaw=fill(log.yaw), valid=valid,
                    timestamp_micros=fill(log.timestamp_micros))
  return sc.replace(log_trajectory=log)


def _expert_rollout(config, metrics_fn=None):
  policy = agents.make_expert_policy(dynamics.get_dynamics(config.dynamics))
  return jax.jit(lambda s, r: env.rollout(
      s, policy=policy, params=None, rng=r, config=config,
      metrics_fn=metrics_fn))


def test_reset_semantics():
  sc = _scenario()
  state = env.reset(sc, SimConfig(environment='waymax', agents='idm'))
  sim, log = state.sim_trajectory, sc.log_trajectory
  assert int(state.timestep) == datatypes.CURRENT_TIME_INDEX
  np.testing.assert_array_equal(sim.x[:, :11], log.x[:, :11])
  np.testing.assert_array_equal(sim.valid[:, :11], log.valid[:, :11])
  assert not bool(jnp.any(sim.valid[:, 11:]))
  assert bool(jnp.all(sim.x[:, 11:] == -1))
  np.testing.assert_array_equal(state.object_metadata.is_controlled,
                                sc.object_metadata.is_sdc)
  # IDM drives non-SDC objects valid at frame 0 (quirk: 5, 6, 7 replay).
  controlled = np.asarray(state.sim_agent_controlled)
  assert not controlled[2] and not controlled[5:].any()
  assert controlled[[0, 1, 3, 4]].all()
  # The planning harness drives every non-SDC object, with no exclusion.
  harness = np.asarray(env.reset(sc, SimConfig()).sim_agent_controlled)
  np.testing.assert_array_equal(harness, np.arange(NUM_OBJECTS) != 2)
  assert not bool(jnp.any(env.reset(sc, SimConfig(agents='log'))
                          .sim_agent_controlled))


def test_environment_defaults_and_overrides():
  harness, upstream = SimConfig(), SimConfig(environment='waymax')
  assert (harness.removes_agents_at_route_end, harness.new_objects_enter,
          harness.frame0_exclusion) == (True, 'log_replayed', False)
  assert (upstream.removes_agents_at_route_end, upstream.new_objects_enter,
          upstream.frame0_exclusion) == (False, 'all', True)
  override = SimConfig(invalidate_on_end=False, allow_new_objects=True)
  assert not override.removes_agents_at_route_end
  assert override.new_objects_enter == 'all'
  assert SimConfig(environment='waymax',
                   allow_new_objects=False).new_objects_enter == 'none'
  with pytest.raises(ValueError, match='environment'):
    SimConfig(environment='latentdriver')


@pytest.mark.parametrize('agents_name', ['idm', 'log', 'constant_velocity'])
def test_harness_lets_no_simulated_object_enter_after_frame_10(agents_name):
  # Objects 5 and 6 are invalid at frame 10 and logged from frames 20-59:
  # the harness keeps them out when its agents drive them (IDM, constant
  # velocity), but replays them as logged under log agents (its
  # non-reactive evaluation); upstream Waymax's environment lets them enter
  # from the log whatever the agents.
  sc = _scenario()
  for environment in ('harness', 'waymax'):
    config = SimConfig(environment=environment, agents=agents_name)
    enter = environment == 'waymax' or agents_name == 'log'
    out = _expert_rollout(config)(env.reset(sc, config), jax.random.key(0))
    entered = np.asarray(out.final_state.sim_trajectory.valid)[5:7, 11:]
    assert entered.any() == enter, (environment, agents_name)
    if agents_name == 'log':
      sim, log = out.final_state.sim_trajectory, sc.log_trajectory
      np.testing.assert_array_equal(np.asarray(sim.valid)[5:7],
                                    np.asarray(log.valid)[5:7])
      np.testing.assert_array_equal(np.asarray(sim.x)[5:7],
                                    np.asarray(log.x)[5:7])


@functools.lru_cache(maxsize=None)
def _jit_step(config):
  return jax.jit(lambda s, a: env.step(s, a, config))


@pytest.mark.parametrize('agents_name', ['log', 'idm'])
def test_step_uncontrolled_take_log_and_ego_takes_action(agents_name):
  sc = _scenario()
  config = SimConfig(agents=agents_name, dynamics='delta_global')
  state = env.reset(sc, config)
  action = dynamics.Action.create(jnp.asarray([0.5, -0.25, 0.125]))
  nxt = _jit_step(config)(state, action)
  assert int(nxt.timestep) == 11
  sim, log = nxt.sim_trajectory, sc.log_trajectory
  np.testing.assert_allclose(sim.x[2, 11], log.x[2, 10] + 0.5, rtol=1e-6)
  np.testing.assert_allclose(sim.y[2, 11], log.y[2, 10] - 0.25, rtol=1e-6)
  np.testing.assert_allclose(sim.vel_x[2, 11], 5.0, rtol=1e-5)
  uncontrolled = ~np.asarray(nxt.sim_agent_controlled)
  uncontrolled[2] = False
  np.testing.assert_array_equal(np.asarray(sim.x[:, 11])[uncontrolled],
                                np.asarray(log.x[:, 11])[uncontrolled])
  np.testing.assert_array_equal(sim.timestamp_micros[:, 11],
                                log.timestamp_micros[:, 11])
  if agents_name == 'idm':
    moved = np.asarray(nxt.sim_agent_controlled)
    assert moved.any()
    # IDM objects are not on their log (their speed differs).
    assert not np.allclose(np.asarray(sim.x[:, 11])[moved],
                           np.asarray(log.x[:, 11])[moved])


@pytest.mark.parametrize('allow_new_objects', [True, False, None])
def test_rollout_valid_flags_follow_the_log_for_log_agents(allow_new_objects):
  config = SimConfig(agents='log', allow_new_objects=allow_new_objects)
  sc = _scenario()
  out = _expert_rollout(config)(env.reset(sc, config), jax.random.key(0))
  sim_valid = np.asarray(out.final_state.sim_trajectory.valid)
  log_valid = np.asarray(sc.log_trajectory.valid)
  if allow_new_objects in (True, None):  # None: the harness's own rule
    np.testing.assert_array_equal(sim_valid, log_valid)
  else:
    # Objects 5, 6 were invalid at frame 10 and may not appear.
    assert not sim_valid[5:7, 11:].any()
    np.testing.assert_array_equal(sim_valid[:5], log_valid[:5])


@pytest.mark.parametrize('name', ['delta_local', 'delta_global', 'state'])
def test_expert_rollout_reproduces_the_log(name):
  # Upstream's environment: objects enter from the log, as they are logged.
  config = SimConfig(environment='waymax', agents='log', dynamics=name)
  sc = _scenario()
  out = _expert_rollout(config)(env.reset(sc, config), jax.random.key(0))
  sim, log = out.final_state.sim_trajectory, sc.log_trajectory
  assert int(out.final_state.timestep) == 90
  both = np.asarray(sim.valid & log.valid)
  np.testing.assert_array_equal(np.asarray(sim.valid), np.asarray(log.valid))
  for field in ('x', 'y', 'yaw'):
    np.testing.assert_allclose(np.asarray(getattr(sim, field))[both],
                               np.asarray(getattr(log, field))[both],
                               atol=1e-4, err_msg=field)
  assert out.ego_actions.data.shape == (80, dynamics.get_dynamics(name)
                                        .action_dim)
  assert bool(jnp.all(out.ego_actions.valid))


def test_metrics_are_the_state_before_each_step_plus_the_final_state():
  config = SimConfig(agents='log')
  sdc_x = lambda s: {'t': s.timestep,
                     'x': agents.select_object(
                         dynamics.get_frame(s.sim_trajectory, s.timestep),
                         s.sdc_index).x}
  sc = _scenario()
  out = _expert_rollout(config, sdc_x)(env.reset(sc, config),
                                       jax.random.key(0))
  np.testing.assert_array_equal(out.metrics['t'], np.arange(10, 91))
  np.testing.assert_allclose(out.metrics['x'], sc.log_trajectory.x[2, 10:],
                             atol=1e-4)


def test_vmapped_rollout_with_per_scenario_closures_matches_batched():
  config = SimConfig(agents='idm')
  scenarios = [_scenario(seed, sdc=seed % 3) for seed in range(3)]
  batch = datatypes.stack_scenarios(scenarios)
  offsets = jnp.asarray([100.0, 200.0, 300.0])  # per-scenario static data
  policy = agents.make_expert_policy(dynamics.DeltaLocal())

  def one(state, offset, rng):
    return env.rollout(state, policy=policy, params=None, rng=rng,
                       config=config,
                       metrics_fn=lambda s: s.timestep + offset)

  states = env.reset(batch, config)
  rngs = jax.random.split(jax.random.key(0), 3)
  vmapped = jax.jit(jax.vmap(one))(states, offsets, rngs)
  np.testing.assert_allclose(vmapped.metrics,
                             np.arange(10, 91)[None] + offsets[:, None])
  # Batch-agnostic path: the whole batch through one rollout, reading
  # frames by scalar index.
  batched = jax.jit(lambda s, r: env.rollout(
      s, policy=policy, params=None, rng=r, config=config,
      start_timestep=10))(states, jax.random.key(0))
  assert batched.ego_actions.data.shape == (3, 80, 3)
  np.testing.assert_array_equal(batched.final_state.timestep, [90] * 3)
  for i, sc in enumerate(scenarios):
    single = _expert_rollout(config)(env.reset(sc, config),
                                     jax.random.key(0))
    np.testing.assert_allclose(
        vmapped.final_state.sim_trajectory.x[i],
        single.final_state.sim_trajectory.x, atol=1e-4)
    np.testing.assert_allclose(
        batched.final_state.sim_trajectory.x[i],
        single.final_state.sim_trajectory.x, atol=1e-4)


def test_constant_velocity_ego_moves_straight():
  config = SimConfig(agents='log', dynamics='delta_local')
  sc = sim_helpers.straight_line_scenario([[0, 0], [30, 30]], [0.4, 0.0],
                                          [5.0, 1.0], accels=[1.0, 0.0])
  policy = agents.make_constant_velocity_policy(dynamics.DeltaLocal())
  out = jax.jit(lambda s: env.rollout(s, policy=policy, params=None,
                                      rng=jax.random.key(0), config=config))(
                                          env.reset(sc, config))
  sim, log = out.final_state.sim_trajectory, sc.log_trajectory
  speed = float(np.hypot(log.vel_x[0, 10], log.vel_y[0, 10]))
  np.testing.assert_allclose(sim.x[0, 90], log.x[0, 10] + 8 * speed *
                             np.cos(0.4), rtol=1e-4)
  np.testing.assert_allclose(sim.yaw[0, 10:], 0.4, rtol=1e-5)


def test_config_mapping_and_errors():
  config = sim_config_from({'agents': 'log', 'dynamics': 'bicycle',
                            'idm': {'desired_vel': 20.0}})
  assert config.idm.desired_vel == 20.0 and config.dynamics == 'bicycle'
  with pytest.raises(ValueError, match='sim.*agentz'):
    sim_config_from({'agentz': 'log'})
  with pytest.raises(ValueError, match='dynamics'):
    SimConfig(dynamics='unicycle')
  with pytest.raises(ValueError, match='lookahead_num_points'):
    sim_config_from({'idm': {'lookahead_num_points': 0}})
  with pytest.raises(ValueError, match='desired_vel'):
    sim_config_from({'idm': {'desired_vel': 0.0}})
  sc = _scenario()
  short = sc.replace(
      log_trajectory=sc.log_trajectory.slice_time(0, 50),
      log_traffic_light=jax.tree.map(lambda a: a[..., :50],
                                     sc.log_traffic_light))
  with pytest.raises(ValueError, match='frames'):
    env.reset(short, SimConfig())


@pytest.mark.womd
def test_real_scenario_expert_delta_local_zero_divergence_no_overlap(
    womd_example_path):
  scenario = next(iter(reader.read_scenarios(str(womd_example_path))))
  from cplanner_jax.sim import geometry
  config = SimConfig(agents='log', dynamics='delta_local')
  out = _expert_rollout(config)(env.reset(scenario, config),
                                jax.random.key(0))
  sim = out.final_state.sim_trajectory
  log = out.final_state.log_trajectory
  sdc = int(out.final_state.sdc_index)
  both = np.asarray(sim.valid[sdc] & log.valid[sdc])[10:]
  assert both.sum() > 70
  divergence = np.hypot(np.asarray(sim.x[sdc] - log.x[sdc]),
                        np.asarray(sim.y[sdc] - log.y[sdc]))[10:][both]
  assert divergence.max() < 1e-2, divergence.max()
  # Overlap of the SDC with any valid object, frames 10..90 (strict SAT).
  boxes = np.stack([sim.x, sim.y, sim.length, sim.width, sim.yaw], -1)
  overlap = geometry.boxes_overlap(boxes[sdc][None], boxes)  # [N, T]
  others = np.asarray(sim.valid).copy()
  others[sdc] = False
  assert not np.any(np.asarray(overlap)[:, 10:] & others[:, 10:]
                    & np.asarray(sim.valid[sdc])[None, 10:])


@pytest.mark.womd
def test_real_scenario_idm_selection_and_rollout(womd_example_path):
  scenario = next(iter(reader.read_scenarios(str(womd_example_path))))
  log = scenario.log_trajectory
  valid0 = np.asarray(log.valid[:, 0])
  upstream = SimConfig(environment='waymax')
  quirk = np.asarray(env.reset(scenario, upstream).sim_agent_controlled)
  fixed = np.asarray(env.reset(scenario, SimConfig(
      environment='waymax',
      fix_frame0_overlap_quirk=True)).sim_agent_controlled)
  assert (~valid0).sum() >= 2  # the quirk needs two invalid frame-0 boxes
  assert not quirk[~valid0].any()  # they all replay the log
  assert fixed[~valid0].all()
  np.testing.assert_array_equal(quirk[valid0], fixed[valid0])
  assert quirk.sum() > 20

  config = SimConfig()  # the planning harness
  state = env.reset(scenario, config)
  controlled = np.asarray(state.sim_agent_controlled)
  assert controlled.sum() == np.asarray(scenario.object_metadata.is_sdc
                                        == False).sum()  # noqa: E712
  out = _expert_rollout(config)(state, jax.random.key(0))
  sim = out.final_state.sim_trajectory
  sdc = int(out.final_state.sdc_index)
  both = np.asarray(sim.valid[sdc] & log.valid[sdc])
  np.testing.assert_allclose(np.asarray(sim.x[sdc])[both],
                             np.asarray(log.x[sdc])[both], atol=1e-2)
  # IDM objects stay on their logged paths: a step that leaves p more than
  # 5 m from its nearest waypoint snaps the agent to that waypoint (or
  # removes it), so no valid agent is ever more than 5 m from its log.
  sim_xy = np.stack([sim.x, sim.y], -1)[controlled][:, 10:]
  sim_valid = np.asarray(sim.valid)[controlled][:, 10:]
  log_xy = np.stack([log.x, log.y], -1)[controlled]
  log_valid = np.asarray(log.valid)[controlled]
  dist = np.linalg.norm(sim_xy[:, :, None] - log_xy[:, None], axis=-1)
  dist = np.where(log_valid[:, None], dist, np.inf).min(-1)
  assert np.all(dist[sim_valid] <= 5.0 + 1e-3), dist[sim_valid].max()
  speed = np.hypot(np.asarray(sim.vel_x), np.asarray(sim.vel_y))
  assert np.all(speed[controlled][:, 10:][sim_valid] <= 30.0 + 0.2)
  # Objects that stand still in the log (parked, queued) stay for the whole
  # episode: only agents faster than 1 m/s at their route's end go.
  log_speed = np.hypot(np.asarray(log.vel_x), np.asarray(log.vel_y))
  still = (controlled & np.asarray(log.valid[:, 10]) &
           np.all(np.where(np.asarray(log.valid), log_speed, 0) < 0.2, -1))
  assert still.sum() >= 5
  assert np.asarray(sim.valid)[still][:, 10:].all()


def test_idm_objects_missing_at_the_start_appear_and_removed_ones_stay_gone():
  # Upstream's environment with invalidate_on_end on. 0: the SDC, far away.
  # 1: IDM-driven at 5 m/s, its log stopping dead at frame 10 (frames 11..90
  # repeat frame 10's position), so at frame 10 its advanced point's nearest
  # waypoint is its last: it has reached the end above 1 m/s and is removed;
  # its log stays valid, but it must not come back. 2: valid at frames
  # 0..4, missing from the log at 5..15 (so invalid at the start), valid
  # again from 16: IDM-controlled (valid at frame 0), it appears on its log
  # at frame 16 and the IDM drives it afterwards.
  valid = np.ones((3, sim_helpers.T), bool)
  valid[2, 5:16] = False
  sc = sim_helpers.straight_line_scenario(
      [[500, 500], [0, 0], [0, 20]], [0.0, 0.0, 0.0], [5.0, 5.0, 8.0],
      valid=valid)
  log = sc.log_trajectory
  stop = lambda a: np.concatenate(
      [a[:, :11], np.repeat(a[:, 10:11], a.shape[1] - 11, 1)], 1)
  rows = lambda a, b: np.where(np.arange(3)[:, None] == 1, b, a)
  sc = sc.replace(log_trajectory=log.replace(
      x=rows(log.x, stop(log.x)), y=rows(log.y, stop(log.y))))
  config = SimConfig(environment='waymax', agents='idm',
                     invalidate_on_end=True)
  state = env.reset(sc, config)
  np.testing.assert_array_equal(state.sim_agent_controlled,
                                [False, True, True])
  out = _expert_rollout(config)(state, jax.random.key(0))
  sim, log = out.final_state.sim_trajectory, sc.log_trajectory
  assert np.asarray(log.valid[1, 11:]).all()
  assert not np.asarray(sim.valid[1, 11:]).any()
  np.testing.assert_array_equal(sim.valid[2, 10:16], False)
  np.testing.assert_array_equal(sim.valid[2, 16:40], True)
  np.testing.assert_allclose(sim.x[2, 16], log.x[2, 16], atol=1e-5)
  # From frame 17 on the IDM drives it (accelerating towards 30 m/s, faster
  # than its 8 m/s log).
  assert float(sim.x[2, 40]) > float(log.x[2, 40]) + 1.0


def test_a_wrong_shaped_action_names_the_policy_and_both_shapes():
  sc = _scenario()
  state = env.reset(sc, SimConfig(agents='log'))

  def two_dim_policy(params, observation, rng):
    del params, observation, rng
    return dynamics.Action(data=jnp.zeros(2), valid=jnp.ones(1, bool))

  with pytest.raises(ValueError, match=r'two_dim_policy.*\(2,\).*\(3,\)'):
    env.rollout(state, policy=two_dim_policy, params=None,
                rng=jax.random.key(0), config=SimConfig(agents='log'))
  with pytest.raises(TypeError, match='lambda.*expected an Action'):
    env.rollout(state, policy=lambda p, o, r: jnp.zeros(3), params=None,
                rng=jax.random.key(0), config=SimConfig(agents='log'))


@pytest.mark.parametrize('sdc_slots', [[], [2, 3]])
def test_reset_refuses_a_scenario_without_exactly_one_sdc(sdc_slots):
  sc = _scenario()
  is_sdc = np.zeros(NUM_OBJECTS, bool)
  is_sdc[sdc_slots] = True
  bad = sc.replace(object_metadata=sc.object_metadata.replace(is_sdc=is_sdc))
  with pytest.raises(ValueError,
                     match=rf"is_sdc' marks {len(sdc_slots)} objects"):
    env.reset(bad, SimConfig())
  with pytest.raises(ValueError, match='exactly one SDC'):
    datatypes.check_scenario(datatypes.stack_scenarios([sc, bad]))
