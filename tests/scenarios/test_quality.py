"""Quality of a generated suite (500 scenarios; `CPLANNER_SUITE_TEST_N=1000`
for 1,000, see conftest.py), scored with the simulator's own metrics on the
records read back from disk."""

import collections
from concurrent import futures
import multiprocessing

import numpy as np
import pytest

from cplanner_jax.data import datatypes, reader
from cplanner_jax.scenarios import families, statistics, validate

from tests import xla_helpers
from tests.scenarios import quality_helpers

from .conftest import SUITE_SIZE

pytestmark = pytest.mark.slow


@pytest.fixture(scope='module')
def verdicts(generated_suite, generated_scenarios):
  """Each scenario's verdict, scored from disk a shard per worker process,
  with XLA's optimisations on (tests/xla_helpers.py): the scoring runs a
  thousand times."""
  paths = reader.expand_spec(generated_suite[1])
  with xla_helpers.optimised(), futures.ProcessPoolExecutor(
      2, mp_context=multiprocessing.get_context('spawn')) as pool:
    out = [v for shard in pool.map(quality_helpers.score_shard, paths)
           for v in shard]
  assert len(out) == len(generated_scenarios)
  return out


def test_suite_size_and_manifest(generated_suite, generated_scenarios):
  manifest, _ = generated_suite
  assert len(generated_scenarios) == SUITE_SIZE == manifest['num_scenarios']
  assert set(manifest['families']) == set(families.FAMILIES)
  assert sum(manifest['families'].values()) == SUITE_SIZE
  for family, rate in manifest['rejection_rate'].items():
    assert 0.0 <= rate < 0.8, (family, rate)
  ids = [s.id for s in generated_scenarios]
  assert len(set(ids)) == len(ids)


def test_expert_sdc_never_collides_or_leaves_the_road(verdicts):
  assert sum(v.sdc_overlap_frames for v in verdicts) == 0
  assert sum(v.sdc_offroad_frames for v in verdicts) == 0


def test_every_vehicle_within_kinematic_limits(verdicts):
  assert sum(v.infeasible_vehicle_steps for v in verdicts) == 0
  assert sum(v.metric_infeasible_steps for v in verdicts) == 0
  assert max(v.max_abs_accel for v in verdicts) <= validate.MAX_ACCEL + 1e-3
  assert max(v.max_abs_curvature
             for v in verdicts) <= validate.MAX_CURVATURE + 1e-3
  # ... and the limits are actually approached (hard braking, tight turns).
  assert max(v.max_abs_accel for v in verdicts) > 4.0
  assert max(v.max_abs_curvature for v in verdicts) > 0.15


def test_every_family_and_mode_occurs(generated_suite):
  manifest, _ = generated_suite
  for family in families.FAMILIES:
    assert manifest['families'][family] >= SUITE_SIZE // 20
    assert set(manifest['modes'][family]) == set(families.MODES[family])


def test_scene_contents_look_like_womd(generated_scenarios):
  counts = collections.Counter()
  objects, valid_now, sdc_speed, late, early_leave = [], [], [], 0, 0
  lane_types = collections.Counter()
  polylines, stop_signs = [], 0
  for s in generated_scenarios:
    valid = np.asarray(s.log_trajectory.valid)
    present = valid.any(1)
    objects.append(present.sum())
    valid_now.append(valid[:, datatypes.CURRENT_TIME_INDEX].sum())
    types = np.asarray(s.object_metadata.object_types)[present]
    counts.update(types.tolist())
    sdc = int(np.argmax(s.object_metadata.is_sdc))
    assert valid[sdc].all()
    sdc_speed.append(float(np.hypot(s.log_trajectory.vel_x[sdc, 10],
                                    s.log_trajectory.vel_y[sdc, 10])))
    late += int((present & ~valid[:, 0]).sum())
    early_leave += int((present & ~valid[:, -1]).sum())
    rg = s.roadgraph_points
    edge = np.asarray(rg.is_road_edge)
    assert edge.sum() > 500
    lane = np.isin(np.asarray(rg.types), (datatypes.MapType.LANE_FREEWAY,
                                          datatypes.MapType.LANE_SURFACE_STREET))
    assert (lane & np.asarray(rg.valid)).sum() > 300
    lane_types.update(set(np.asarray(rg.types)[np.asarray(rg.valid)].tolist())
                      & {datatypes.MapType.LANE_FREEWAY,
                         datatypes.MapType.LANE_BIKE_LANE})
    near = statistics.map_contents(s)
    polylines.append(near['lane_polylines'])
    stop_signs += near['has_stop_sign']
  # Street networks: side streets and driveways along every corridor and
  # junction arm (suite 2.2; 200 validation scenes: a median of 17 lane
  # segments within 50 m of the SDC, stop signs in 55 % of scenes; suite
  # 2.1: 6 and 12 %; WOMD's 3 shared scenes: 53 and 33 %).
  assert np.median(polylines) >= 10
  assert stop_signs >= 0.3 * len(polylines)
  # Freeways and bike lanes as in WOMD (12 % and 8 % of its lanes).
  assert lane_types[datatypes.MapType.LANE_FREEWAY] >= 0.02 * len(objects)
  assert lane_types[datatypes.MapType.LANE_BIKE_LANE] >= 0.05 * len(objects)
  total = sum(counts.values())
  assert counts[1] / total > 0.6                 # mostly vehicles
  assert counts[2] > 0 and counts[3] > 0         # some pedestrians, cyclists
  # Object counts spread below the 128 slots rather than filling them
  # (160 suite-2.2.0 scenes: mean 88.5, 10 % of scenes at 128).
  objects = np.asarray(objects)
  assert 60 <= np.mean(objects) <= 115
  assert np.mean(objects >= 128) < 0.3
  assert np.mean(valid_now) >= 15
  # SDC speeds at frame 10: some SDCs wait at rest (queues, stop signs,
  # yields), most drive, some fast (the same scenes: 14 % below 0.5 m/s,
  # 30 % above 10 m/s, at most 25.5 m/s).
  sdc_speed = np.asarray(sdc_speed)
  assert max(sdc_speed) <= 35.0  # freeways
  assert 0.03 <= np.mean(sdc_speed < 0.5) <= 0.35
  assert np.mean(sdc_speed > 10.0) >= 0.1
  assert np.mean(sdc_speed) > 4.0
  assert late > 0 and early_leave > 0            # objects enter and leave view


def test_every_scene_is_dense_and_mostly_vehicles(generated_scenarios,
                                                   suite_config):
  """docs/SCENARIOS.md: 20-130 objects per scene, most of them vehicles (WOMD:
  83-128 object slots, 50-84 valid at the current frame)."""
  assert suite_config.min_num_objects >= 20
  objects, valid_now = [], []
  for s in generated_scenarios:
    valid = np.asarray(s.log_trajectory.valid)
    present = valid.any(1)
    types = np.asarray(s.object_metadata.object_types)[present]
    assert present.sum() >= 20, s.id
    assert (types == datatypes.ObjectType.VEHICLE).mean() > 0.5, s.id
    objects.append(present.sum())
    valid_now.append(valid[:, datatypes.CURRENT_TIME_INDEX].sum())
  # Dense on average, not just above the floor.
  assert np.mean(objects) >= 70 and np.mean(valid_now) >= 45
  assert np.percentile(objects, 10) >= 40
