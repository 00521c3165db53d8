"""Closed-loop evaluation of an ego policy on WOMD records.

    python -m cplanner_jax.evaluate --config configs/evaluate.py \
        --config.data.path='out/demo/validation/validation.tfrecord*' \
        --config.policy.name=expert --config.sim.agents=idm

Defaults are the planning protocol (`cplanner_jax.sim.config.PROTOCOL`, after
`docs/LATENTDRIVER.md`): the planning harness's environment with IDM agents,
DeltaLocal waypoints, 80 steps from frame 10, the SDC scored alone with exact
metrics.
"""

import ml_collections

from cplanner_jax.sim.config import PROTOCOL


def get_config() -> ml_collections.ConfigDict:
  config = ml_collections.ConfigDict()

  config.data = ml_collections.ConfigDict()
  # A file, a glob or a sharded spec `path@N` (`cplanner_jax.data.reader`).
  # Default: the validation split that `make demo` generates.
  config.data.path = 'out/demo/validation/validation.tfrecord*'
  # 'auto' | 'example' | 'scenario'.
  config.data.record_format = 'auto'
  # Evaluate the first this many records of the spec (-1: all); a bad one
  # among them counts (`reader.read_indexed_scenarios`).
  config.data.max_scenarios = -1
  # WOMD v1.1 padding: 128 objects, 20,000 roadgraph points.
  config.data.max_num_objects = 128
  config.data.max_num_roadgraph_points = 20_000

  config.policy = ml_collections.ConfigDict()
  # A method of `cplanner_jax.configs.methods`: 'expert' |
  # 'constant_velocity' | learned (these need `checkpoint`, a workdir of
  # that planner kind): 'consistency' | 'diffusion' | 'mlp' | 'plant'.
  # 'mlp_decoder' is still read as 'mlp'.
  config.policy.name = 'expert'
  config.policy.label = ''  # Row name in the printed table ('' = name).
  # A training workdir (or a copy: config.json plus best/ or checkpoints/).
  config.policy.checkpoint = ''
  # Sampler steps: consistency 1 (the paper) or more; diffusion DPM-Solver
  # steps (None: the method's `default_steps`, 10 for diffusion, 1
  # otherwise).
  config.policy.steps = ml_collections.config_dict.placeholder(int)
  config.policy.num_candidates = 1

  # `cplanner_jax.sim.config.SimConfig` fields. The defaults are the planning
  # protocol, defined once in `cplanner_jax.sim.config.PROTOCOL`.
  config.sim = ml_collections.ConfigDict()
  # 'harness' (the planning harness: every non-SDC IDM-driven, no object the
  # agents drive enters after frame 10 while log-replayed ones appear as
  # logged, agents at their route's end removed above 1 m/s)
  # | 'waymax' (upstream Waymax's planning environment).
  config.sim.environment = PROTOCOL.environment
  config.sim.agents = PROTOCOL.agents  # 'idm' | 'log' | 'constant_velocity'
  config.sim.dynamics = PROTOCOL.dynamics  # waypoint actions (dx, dy, dyaw)
  # Overrides of the environment's own setting (None keeps it).
  config.sim.invalidate_on_end = ml_collections.config_dict.placeholder(bool)
  # True: every object may enter after frame 10; False: none.
  config.sim.allow_new_objects = ml_collections.config_dict.placeholder(bool)
  # Only the 'waymax' environment excludes frame-0 overlaps from IDM.
  config.sim.fix_frame0_overlap_quirk = PROTOCOL.fix_frame0_overlap_quirk
  config.sim.num_steps = PROTOCOL.num_steps  # frames 10 -> 90
  # 'jax' (this package) | 'waymax' (real Waymax, installed from source).
  config.sim.backend = 'jax'

  config.metrics = ml_collections.ConfigDict()
  # The SDC's off-road by the brute-force nearest road-edge point (exact
  # everywhere). Only the SDC is scored, so this costs 4 corners x R points
  # a step, less than the rollout; False uses the grid index
  # (sim/metrics/offroad.py: exact near road edges only).
  config.metrics.exact_offroad = True
  config.metrics.arrival_thresholds = (0.75, 0.8, 0.85, 0.9, 0.95)

  # Rounded up to a multiple of the local devices (the batch is split over
  # them).
  config.batch_size = 16
  # Scenarios vmapped together inside a batch; chunks run sequentially.
  config.chunk_size = 4
  config.seed = 0
  config.output_dir = '/tmp/cplanner_eval'
  config.save_trajectories = False
  # A run of the same config finding rows in output_dir (a killed run)
  # continues after them; another config's rows are replaced.
  config.resume = True
  config.progress_bar = True
  return config
