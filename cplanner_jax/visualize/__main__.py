"""`python -m cplanner_jax.visualize`: an evaluated rollout to a video."""

import sys

from cplanner_jax.visualize import rollout

if __name__ == '__main__':
  sys.exit(rollout.main())
