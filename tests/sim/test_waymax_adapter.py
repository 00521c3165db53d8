"""The optional Waymax backend.

The refusals need no Waymax and run everywhere. The comparisons with this
package's simulator need real Waymax (installed from source,
`docs/waymax_backend.md`) and skip without it.
"""

import dataclasses

import jax
import numpy as np
import pytest

import sim_helpers
from cplanner_jax.data import datatypes
from cplanner_jax.data import reader
from cplanner_jax.sim import agents, dynamics, env, waymax_adapter
from cplanner_jax.sim.config import IDMConfig, SimConfig

# Settings Waymax's planning environment runs as SimConfig means them.
SUPPORTED = (
    dict(environment='waymax', agents='idm'),
    dict(environment='waymax', agents='log'),
    dict(environment='waymax', agents='idm', allow_new_objects=False),
    dict(environment='waymax', agents='idm', dynamics='delta_global'),
    dict(environment='harness', agents='log'),
    dict(environment='harness', agents='log', allow_new_objects=False),
)
# Settings it cannot run faithfully, and the setting each error must name.
REFUSED = (
    (dict(), "config.sim.environment='harness'"),  # the protocol, IDM
    (dict(agents='constant_velocity'), "config.sim.environment='harness'"),
    (dict(invalidate_on_end=False), "config.sim.environment='harness'"),
    (dict(environment='waymax', agents='constant_velocity'),
     "config.sim.agents='constant_velocity'"),
    (dict(environment='waymax', fix_frame0_overlap_quirk=True),
     'config.sim.fix_frame0_overlap_quirk=True'),
    (dict(environment='waymax', invalidate_on_end=True),
     'config.sim.invalidate_on_end=True'),
    (dict(environment='waymax', idm=IDMConfig(desired_vel=20.0)),
     'config.sim.idm='),
)


def _require_waymax():
  if not waymax_adapter.available():
    pytest.skip('real Waymax is not importable (install it from source, '
                'docs/waymax_backend.md; the PyPI name is squatted)')


def test_missing_waymax_raises_a_clear_error():
  if waymax_adapter.available():
    pytest.skip('Waymax is installed')
  with pytest.raises(waymax_adapter.WaymaxUnavailableError,
                     match="backend='waymax'"):
    waymax_adapter.make_environment(
        SimConfig(environment='waymax', backend='waymax'))


@pytest.mark.parametrize('settings, names', REFUSED)
def test_unfaithful_settings_are_refused_before_waymax_is_imported(
    settings, names, monkeypatch):
  config = SimConfig(backend='waymax', **settings)

  def no_import():
    raise AssertionError('Waymax imported before the setting was checked')

  monkeypatch.setattr(waymax_adapter, 'import_waymax', no_import)
  for call in (lambda: waymax_adapter.check_supported(config),
               lambda: waymax_adapter.make_environment(config),
               lambda: waymax_adapter.rollout(
                   sim_helpers.random_scenario(4, 0), policy=None,
                   params=None, rng=jax.random.key(0), config=config)):
    with pytest.raises(waymax_adapter.UnsupportedOnWaymaxError) as error:
      call()
    message = str(error.value)
    assert names in message
    assert "config.sim.backend='jax'" in message  # the alternative


def test_faithful_settings_pass_the_check():
  for settings in SUPPORTED:
    waymax_adapter.check_supported(SimConfig(backend='waymax', **settings))
  # Log agents have no agent to exclude or remove: these settings are moot.
  waymax_adapter.check_supported(SimConfig(
      backend='waymax', agents='log', fix_frame0_overlap_quirk=True,
      invalidate_on_end=True))


def test_state_round_trip():
  _require_waymax()
  state = env.reset(sim_helpers.random_scenario(6, 0))
  back = waymax_adapter.from_waymax_state(
      waymax_adapter.to_waymax_state(state), state)
  for a, b in zip(jax.tree.leaves(state), jax.tree.leaves(back)):
    np.testing.assert_array_equal(a, b)


def _entering_scenario():
  """Random objects; 5 and 6 are invalid until frame 20 (they enter after
  the current frame, and at frame 0 their invalid boxes "overlap", so
  upstream's IDM leaves them to the log), 3 overlaps 4 at frame 0 only, 7
  is padding."""
  sc = sim_helpers.random_scenario(8, 1, num_invalid=1)
  log = sc.log_trajectory
  valid = np.asarray(log.valid).copy()
  valid[5:7, :20] = False
  x, y = np.asarray(log.x).copy(), np.asarray(log.y).copy()
  x[3, 0], y[3, 0] = x[4, 0], y[4, 0]
  fill = lambda a: np.where(valid, a, -1).astype(np.asarray(a).dtype)
  log = log.replace(x=fill(x), y=fill(y), z=fill(log.z),
                    vel_x=fill(log.vel_x), vel_y=fill(log.vel_y),
                    yaw=fill(log.yaw), valid=valid,
                    timestamp_micros=fill(log.timestamp_micros))
  return sc.replace(log_trajectory=log)


def _assert_rollouts_agree(scenario, config):
  """Every field of every object at every frame, and the SDC's actions."""
  policy = agents.make_expert_policy(dynamics.get_dynamics(config.dynamics))
  theirs = waymax_adapter.rollout(scenario, policy=policy, params=None,
                                  rng=jax.random.key(0), config=config)
  jax_config = dataclasses.replace(config, backend='jax')
  ours = env.rollout(env.reset(scenario, jax_config), policy=policy,
                     params=None, rng=jax.random.key(0), config=jax_config)
  a, b = theirs.final_state.sim_trajectory, ours.final_state.sim_trajectory
  np.testing.assert_array_equal(a.valid, b.valid)
  assert np.asarray(b.valid)[:, datatypes.CURRENT_TIME_INDEX + 1:].any()
  # Waymax does not take z from the log for the objects that replay it: it
  # keeps their z at the current frame's (the fill -1 for one that enters
  # later), where this package takes the log's. No metric reads another
  # object's z; z is compared on the objects someone drives (both keep z).
  state = ours.final_state
  driven = np.asarray(state.sim_agent_controlled | state.object_metadata.is_sdc)
  assert driven.any()
  for name in ('x', 'y', 'z', 'vel_x', 'vel_y', 'yaw', 'timestamp_micros',
               'length', 'width', 'height'):
    theirs_f = np.asarray(getattr(a, name))
    ours_f = np.asarray(getattr(b, name))
    if name == 'z':
      theirs_f, ours_f = theirs_f[driven], ours_f[driven]
    np.testing.assert_allclose(theirs_f, ours_f, atol=1e-3, err_msg=name)
  np.testing.assert_allclose(theirs.ego_actions.data, ours.ego_actions.data,
                             atol=1e-4)


@pytest.mark.parametrize('settings', SUPPORTED)
def test_expert_rollout_matches_ours_on_every_object(settings):
  _require_waymax()
  config = SimConfig(backend='waymax', **settings)
  _assert_rollouts_agree(_entering_scenario(), config)


@pytest.mark.womd
@pytest.mark.slow
@pytest.mark.parametrize('settings', SUPPORTED[:2] + SUPPORTED[4:5])
def test_expert_rollout_matches_ours_on_the_real_record(settings,
                                                        womd_example_path):
  _require_waymax()
  scenario = next(iter(reader.read_scenarios(str(womd_example_path))))
  _assert_rollouts_agree(scenario, SimConfig(backend='waymax', **settings))
