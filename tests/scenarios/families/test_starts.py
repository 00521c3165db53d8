"""Stopped starts (queues, waiting turns) and the lead's reason to brake."""

import numpy as np
import pytest

from cplanner_jax.data import datatypes
from cplanner_jax.scenarios import assemble, families, statistics

NOW = datatypes.CURRENT_TIME_INDEX


def _rollout(family, seed, mode):
  scene = families.build(family, np.random.default_rng(seed), mode)
  out = assemble.rollout_scene(scene)
  x, y, _, _, _ = assemble._trajectories(scene, out)
  return scene, np.stack([x, y], -1)


def _speeds(xy):
  return np.linalg.norm(np.diff(xy, axis=-2), axis=-1) / 0.1


@pytest.mark.parametrize('family', ['cruise', 'unprotected_left',
                                    'stop_sign'])
def test_a_waiting_sdc_is_at_rest_now_and_moves_off_later(family):
  """Some seeds start the SDC held (a queue, a gap, a stop sign): at rest
  at the current frame in both modes, and on its way within the log in at
  least one (a yielding SDC may still be waiting at the log's end)."""
  held, moved = 0, 0
  # Seeds until four held starts (stop_sign holds in about 1 of 5: suite
  # 2.2, 8 of seeds 0-39, 1 of seeds 0-11).
  for seed in range(40):
    if held >= 4:
      break
    travelled = []
    for mode in families.MODES[family]:
      scene, xy = _rollout(family, seed, mode)
      sdc = scene.agents[scene.sdc]
      if sdc.hold is None:
        continue
      speed = _speeds(xy[scene.sdc])
      assert speed[NOW - 1] < statistics.STOPPED_SPEED, (family, seed, mode)
      travelled.append(np.linalg.norm(xy[scene.sdc, -1] -
                                      xy[scene.sdc, NOW]))
    if travelled:
      held += 1
      moved += max(travelled) > 5.0
  assert held >= 3, (family, held)
  # A stop-sign SDC may find no gap in a long cross stream within the log
  # (seed 4: two cars 3 s apart at 10 m/s, one after the other).
  assert moved >= 0.75 * held, (family, moved, held)


def test_a_queue_moves_off_head_first():
  """Each queued car sets off after the one ahead of it."""
  queues = 0
  for seed in range(12):
    scene = families.build('cruise', np.random.default_rng(seed), 'fast')
    sdc = scene.agents[scene.sdc]
    # The SDC's queue (side-street cars wait at their stop signs too).
    held = [a for a in scene.agents if a.hold is not None and
            a.route is sdc.route]
    if len(held) < 2:
      continue
    queues += 1
    by_position = sorted(held, key=lambda a: a.s0)
    releases = [a.hold[2] for a in by_position]
    assert releases == sorted(releases, reverse=True), releases
    # Each stands its rest gap behind the next.
    for back, front in zip(by_position, by_position[1:]):
      gap = (front.s0 - front.length / 2) - (back.s0 + back.length / 2)
      np.testing.assert_allclose(gap, back.min_gap, atol=1e-9)
  assert queues >= 3, queues


def test_a_lead_braking_to_a_halt_stops_behind_a_stopped_car():
  """IDM agents see why the lead brakes: a stopped car it halts behind, at
  no less than IDM's 2 m rest gap, never touching it."""
  blocked = 0
  for seed in range(10):
    scene, xy = _rollout('lead_brake', seed, 'keep')
    lead = scene.agents[1]
    if lead.brake[2] != 0.0:
      continue
    blocked += 1
    blocker = [i for i, a in enumerate(scene.agents) if a.role == 'stopped']
    assert len(blocker) == 1, seed
    b = blocker[0]
    bumper_gap = (np.linalg.norm(xy[b, -1] - xy[1, -1]) -
                  (lead.length + scene.agents[b].length) / 2)
    # The rest gap drawn, give or take the chord of a curved corridor.
    assert 1.9 <= bumper_gap <= 5.0, (seed, bumper_gap)
    assert np.all(_speeds(xy[b]) < 1e-6), seed
  assert blocked >= 3, blocked
