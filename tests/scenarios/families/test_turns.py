"""The turn families' expert SDC really turns inside the 91-frame log."""

import numpy as np
import pytest

from cplanner_jax.scenarios import families, generate

_NUM_SEEDS = 10
# family -> least |net heading change| (deg) that counts as having turned.
# An unprotected left that waits at the line on green (`LEFT_WAITING`)
# starts from rest, comfortably, and is often still in its turn at the
# log's end: on suite 2.1, seeds 0-39, 23 of 40 had turned 45 degrees and
# 35 of 40 had turned 30.
_TURNED = {'right_turn': 45.0, 'unprotected_left': 30.0, 'u_turn': 150.0}


def _sdc_heading_change(scenario):
  """Net heading change (deg) of the SDC over its valid logged frames."""
  sdc = int(np.nonzero(np.asarray(scenario.object_metadata.is_sdc))[0][0])
  valid = np.asarray(scenario.log_trajectory.valid)[sdc]
  yaw = np.unwrap(np.asarray(scenario.log_trajectory.yaw)[sdc][valid])
  return float(np.degrees(yaw[-1] - yaw[0]))


@pytest.mark.slow
@pytest.mark.parametrize('family', sorted(_TURNED))
def test_go_mode_turns_within_the_log(family, suite_config):
  index = families.FAMILIES.index(family)
  changes = []
  for seed in range(_NUM_SEEDS):
    scenario, _ = generate.generate_one(family, 'train', seed, index,
                                        suite_config, mode='go')
    changes.append(_sdc_heading_change(scenario))
  changes = np.array(changes)
  turned = np.abs(changes) >= _TURNED[family]
  assert turned.mean() >= 0.8, (family, np.round(changes, 1))
  # Turns go the family's way: right is clockwise, left and U anticlockwise.
  sign = -1.0 if family == 'right_turn' else 1.0
  assert (sign * changes[turned] > 0).all(), (family, np.round(changes, 1))
