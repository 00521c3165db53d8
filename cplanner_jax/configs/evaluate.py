"""Closed-loop evaluation of an ego policy on WOMD records.

    python -m cplanner_jax.evaluate --config configs/evaluate.py \
        --config.data.path='out/demo/validation/validation.tfrecord*' \
        --config.policy.name=expert --config.sim.agents=idm

Defaults are the planning protocol (`cplanner_jax.sim.config.PROTOCOL`, after
`docs/LATENTDRIVER.md`): the planning harness's environment with IDM agents,
DeltaLocal waypoints, 80 steps from frame 10, the SDC scored alone with exact
metrics. `sim` is built from `PROTOCOL` and the padding from
`cplanner_jax.data.datatypes.PaddingConfig`, their owners; the rest (data,
policy, metrics, batching, outputs) is owned here.
"""

import ml_collections

from cplanner_jax import config_files
from cplanner_jax.data import datatypes
from cplanner_jax.planning import policy as policy_lib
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
  # WOMD v1.1 padding, owned by the data layer (`PaddingConfig`).
  padding = datatypes.PaddingConfig()
  config.data.max_num_objects = padding.max_num_objects
  config.data.max_num_roadgraph_points = padding.max_num_roadgraph_points

  config.policy = ml_collections.ConfigDict()
  # A method of `cplanner_jax.methods`: 'expert' |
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
  config.policy.num_candidates = policy_lib.PolicyConfig().num_candidates
  # m/s^2: the executed step is at most this much faster than the ego's own
  # last one (`planning.PolicyConfig.max_accel`, its owner; 0 = the plan's
  # step as it is, the paper).
  config.policy.max_accel = policy_lib.PolicyConfig().max_accel

  # The fields of `cplanner_jax.sim.config.SimConfig` (its docstring says
  # what each means), at the planning protocol `PROTOCOL`, their one owner:
  # environment 'harness' | 'waymax'; agents 'idm' | 'log' |
  # 'constant_velocity'; dynamics (the ego's waypoint actions); the
  # overrides invalidate_on_end and allow_new_objects (None keeps the
  # environment's); num_steps (frames 10 -> 90); backend 'jax' | 'waymax'.
  # IDM's parameters (`sim.idm`) are not exposed: the protocol fixes them,
  # and a run's fingerprint (the resumable rows) holds this section.
  config.sim = config_files.config_dict_from(PROTOCOL, omit=('idm',))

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
