"""The shared body of every training config (`configs/<name>.py`).

    python -m cplanner_jax.train --config configs/demo.py --workdir DIR

`get_config(kind, size)` is one planner kind at one model size with the
project's training settings; the named configs (`consistency_planner`,
`diffusion_planner`, `mlp_decoder`, `plant`, `demo`) edit its result. Every
training config has `num_train_steps`, `batch_size`, `eval_every`,
`checkpoint_every` and `seed` at the top level, under those names.

Numbers the paper fixes (docs/PAPER.md): Adam, initial lr 2e-4 with OneCycleLR,
20 epochs over WOMD's 487,002 training scenarios, the L1 ('recon') loss, the
Karras schedule. Open there, chosen here: the batch size, the clipping norm,
the EMA decay, frames per scenario. Changed here for a run whose result does
not hang on its seed: AdamW with masked weight decay, a warm-up + cosine
schedule to 1 % of the peak, and the EMA warm-up (the paper's Adam +
OneCycleLR stays available: `--config.optimizer.schedule=onecycle
--config.optimizer.weight_decay=0`).
"""

import dataclasses

import ml_collections

from cplanner_jax import config_files
from cplanner_jax import methods
from cplanner_jax.configs import evaluate as evaluate_config
from cplanner_jax.configs import generative as generative_config
from cplanner_jax.configs import planner as planner_config
from cplanner_jax.configs import reproduce as reproduce_config
from cplanner_jax.configs import suite as suite_config
from cplanner_jax.configs import tokenizer as tokenizer_config
from cplanner_jax.data import datatypes
from cplanner_jax.planning import policy as policy_lib
from cplanner_jax.train import first_run
from cplanner_jax.train import samples as samples_lib

# WOMD v1.1 training split (docs/PAPER.md).
WOMD_TRAIN_SCENARIOS = 487_002

# Where the embedded suite's splits live by default (owned by the trainer,
# which generates them there on first use).
SUITE_DIR = first_run.SUITE_DIR


def suite_split_path(split: str, name: str = '') -> str:
  """The reader spec of generated `split` shards in `SUITE_DIR/name`
  (`name` defaults to the split's own name)."""
  return f'{SUITE_DIR}/{name or split}/{split}.tfrecord*'


# The checkpoint-selection split: generated validation scenarios of a seed
# no table reports.
SELECTION_SEED = 100
SELECTION_SCENARIOS = 200
SELECTION_PATH = suite_split_path('validation', 'selection')
REPORTED_PATHS = (reproduce_config.DATA_PATH,
                  'out/demo/validation/validation.tfrecord*',
                  suite_split_path('validation'))


def get_config(kind: str = 'consistency',
               size: str = 'paper') -> ml_collections.ConfigDict:
  config = ml_collections.ConfigDict()
  config.planner = planner_config.get_config(size)
  config.planner.kind = kind
  config.planner.action.compand = methods.get(
      kind, 'config.planner.kind').compand
  config.generative = generative_config.get_config()
  config.tokenizer = tokenizer_config.get_config()

  # Scenarios per optimiser step over all devices and processes (each gives
  # `data.frames_per_scenario` samples); must divide by the device count.
  config.batch_size = 256
  config.num_epochs = 20  # docs/PAPER.md; converted to steps below.
  config.num_train_steps = config.num_epochs * WOMD_TRAIN_SCENARIOS // (
      config.batch_size)
  config.eval_every = 2000  # closed-loop validation period, steps
  config.checkpoint_every = 1000  # steps
  config.keep_checkpoints = 3  # the last N are kept (plus the best)
  config.log_every = 50  # TensorBoard scalars period, steps
  config.seed = 0

  config.data = ml_collections.ConfigDict()
  # Any reader spec: generated shards or real WOMD.
  config.data.train_path = suite_split_path('train')
  config.data.record_format = 'auto'  # 'auto' | 'example' | 'scenario'
  # The TFDS array_record dataset is built here on first use (a changed
  # source, padding or tokenizer builds a new one beside it).
  config.data.tfds_dir = 'data_cache/tfds'
  # WOMD v1.1 padding, owned by the data layer (`PaddingConfig`).
  padding = datatypes.PaddingConfig()
  config.data.max_num_objects = padding.max_num_objects
  config.data.max_num_roadgraph_points = padding.max_num_roadgraph_points
  # How samples are drawn, owned by `train/samples.py: SampleConfig`:
  # frames per scenario, and the frames a sample may be drawn at (the
  # closed loop plans at 10 .. 89).
  samples = samples_lib.SampleConfig()
  config.data.frames_per_scenario = samples.frames_per_scenario
  config.data.frame_range = samples.frame_range
  # A train_path or validation.path inside SUITE_DIR (`suite_split_path`)
  # that matches no file is generated there before training starts: this
  # many scenarios of that split, of suite seed `seed` (training) or
  # `validation_seed` (the selection split), with
  # `python -m cplanner_jax.scenarios.generate` and `workers` processes.
  config.data.suite = ml_collections.ConfigDict()
  config.data.suite.train_scenarios = (
      suite_config.get_config().split_sizes.train)
  config.data.suite.validation_scenarios = SELECTION_SCENARIOS
  config.data.suite.seed = 0
  config.data.suite.validation_seed = SELECTION_SEED
  config.data.suite.workers = 2
  config.data.read_threads = 2  # grain's reader threads per process
  config.data.prefetch = 4  # batches
  # States off the log, labelled with the expert's way back
  # (train/samples.py). Each expert step removes 1 / correction_steps of the
  # ego's offset from the log (pose and yaw): back over about a second.
  config.data.correction_steps = samples.correction_steps
  # m/s^2 (0 = off): the labels change the ego's speed by at most this a
  # step, so that they depend on the ego's own speed (DeltaLocal has no
  # inertia). Off: its one run (4.0) did not make the planner read its
  # speed and left the road more (docs/results/collisions.md).
  config.data.correction_max_accel = samples.correction_max_accel
  # The loss weight of samples whose SDC's log is at rest at their frame
  # (1 = the others'). The planners leave queues at rest, and those scenes
  # hold a third of their collisions; weighted 4 in one run they left rest
  # faster, CR unchanged (docs/results/collisions.md, "A sixth").
  config.data.at_rest_weight = samples.at_rest_weight
  # Ego start perturbation: a biased drift of `drift_steps` clipped
  # DeltaLocal steps from the log, then 0..max_correction_steps expert
  # steps. On by default: without it nothing in the data shows a way back
  # from an offset (issue 22: OR 64 -> 3, CR 35 -> 5 on a fresh split).
  # The bounds (m over drift_steps, rad, speed scale) are
  # `PerturbationConfig`'s; the dataclass is off (probability 0) unless a
  # config turns it on, as this one does.
  # Stalls (`stall_probability`: the ego held at rest while its log drives
  # on) stay off: at 0.25 they did not help the one run measured
  # (docs/training_recipe.md, "Stalls").
  config.data.perturbation = config_files.config_dict_from(
      samples_lib.PerturbationConfig(probability=0.5))
  # Closed-loop aggregation (DAgger-style): the first `frames` of each
  # scenario's frames are states the trained policy reaches after
  # `rollout_steps` steps from the log, in the graph, labelled with the
  # expert's way back. On by default, one frame per scenario: it is the
  # lever that made results stop depending on the seed (docs/results/
  # aggregation.md: MLP OR 7.6 -> 0.3, CR 13.1 -> 6.4 over three training
  # seeds), at about rollout_steps planner calls per aggregated frame
  # (2-3x the step time of the small planner). The aggregated frames are
  # the first of each scenario's, and the perturbation above applies only
  # to the rest: at `frames_per_scenario` 1 (the default) no sample is
  # perturbed, unless `perturbed_starts` lets the perturbation's drift move
  # where the rollouts start (off: its one run left the road more, OR 9.0
  # against 0.5 on the selection split, docs/training_recipe.md).
  # `AggregationConfig`'s fields, off (frames 0) unless a config turns it
  # on; params 'ema' | 'current'.
  config.data.aggregation = config_files.config_dict_from(
      dataclasses.replace(samples.aggregation, frames=1))

  # Clipping, then AdamW (trainer.make_optimizer), on a linear warm-up
  # then a cosine to `final_fraction` of the peak (schedule
  # 'warmup_cosine'). The peak is the paper's Adam lr, 2e-4 (the demo's
  # short run takes the top of that range). The cosine ends at 1 % of the
  # peak rather than OneCycle's 1e-8 x peak, so the weights still move over
  # the EMA's last ~1 / (1 - ema_decay) steps instead of the average
  # freezing on an annealed copy. weight_decay 0.01 (PyTorch's AdamW
  # default, BERT's recipe) is decoupled and masked to the weight matrices
  # (trainer.weight_decay_mask: no biases, LayerNorm scales or embeddings):
  # over a few thousand steps at lr <= 5e-4 it shrinks a weight by at most
  # a few %, a mild prior toward small weights, not a constraint.
  config.optimizer = ml_collections.ConfigDict()
  config.optimizer.schedule = 'warmup_cosine'  # | 'onecycle' (the old one)
  config.optimizer.learning_rate = 2e-4  # the peak
  config.optimizer.warmup_fraction = 0.05  # of num_train_steps
  config.optimizer.final_fraction = 0.01  # last step's lr / peak
  config.optimizer.weight_decay = 0.01  # 0: plain Adam
  # schedule='onecycle' only (PyTorch's OneCycleLR, cosine): it warms up
  # from peak / div_factor over pct_start of the run, then anneals to
  # peak / (div_factor * final_div_factor).
  config.optimizer.pct_start = 0.3
  config.optimizer.div_factor = 25.0
  config.optimizer.final_div_factor = 1e4
  config.optimizer.b1 = 0.9
  config.optimizer.b2 = 0.999
  config.optimizer.eps = 1e-8  # Adam's; optax's default
  config.optimizer.grad_clip_norm = 1.0
  # EMA of the parameters: validation, the best checkpoint and the exported
  # planner use it. 0.999 averages about the last 1,000 steps; ema_warmup
  # caps the decay at (1 + step) / (10 + step) so that in a run of a few
  # thousand steps the average forgets the initial weights (without it,
  # 37 % of the EMA is still the initialisation after 1,000 steps).
  # The loss's weight of each action dimension (dx, dy, dyaw): the
  # weighted mean over the standardised dimensions. Equal here: dx
  # weighted 4 left the road more in its one run (OR 12.0 against 0.5 on
  # the selection split, docs/results/collisions.md, "A fifth").
  config.action_loss_weights = (1.0, 1.0, 1.0)
  config.ema_decay = 0.999
  config.ema_warmup = True
  # loss='distill': a diffusion_planner workdir or checkpoint (the teacher).
  config.teacher_checkpoint = ''
  # loss='distill': the student starts from the teacher's weights, as in
  # consistency distillation (Song et al. 2023): its network F is the
  # teacher's, so at step 0 the student is about the teacher's one-step
  # denoiser. Needs the student's time feature to be the teacher's
  # (generative.schedule.time_scale = generative.edm.c_noise_scale).
  config.init_from_teacher = True

  # Closed-loop validation inside training, which also selects the kept
  # checkpoint: the evaluator's batch rollout on a fixed shard, driven by the
  # EMA parameters. Its split is a held-out one of its own generator seed
  # (SELECTION_SEED), never one the tables report:
  #   python -m cplanner_jax.scenarios.generate --split validation \
  #       --num-scenarios 200 --seed 100 --out data_cache/suite/selection
  config.validation = ml_collections.ConfigDict()
  config.validation.path = SELECTION_PATH
  config.validation.num_scenarios = SELECTION_SCENARIOS  # 0: no closed-loop validation
  # The splits the tables report (the reproduction table, `make demo` and
  # the README's earlier validation split, all of validation seed 0): the
  # trainer refuses to train or select on any of them, by path, shared
  # file or generator stream (`train/validation.py: check_selection`).
  config.validation.reported_paths = REPORTED_PATHS
  config.validation.chunk_size = 4
  # The kept best checkpoint minimises (or maximises) this summary entry:
  # 'CR', 'OR', 'PR', 'mAR', 'failure' (collision or off-road, %).
  # mAR (arrival without failure) rewards safety and progress together;
  # minimising 'failure' kept checkpoints that fail less by driving less
  # (docs/results/validation_curves.md: PR 70 at the kept step).
  config.validation.best_metric = 'mAR'
  config.validation.best_mode = 'max'  # 'min' | 'max'
  evaluation = evaluate_config.get_config()
  config.validation.sim = evaluation.sim
  config.validation.metrics = evaluation.metrics
  config.validation.seed = 0
  # How the planner is sampled in closed loop (planning.PolicyConfig).
  config.policy = ml_collections.ConfigDict()
  # The method's default sampler steps (the registry's).
  config.policy.steps = methods.get(kind, 'config.planner.kind').default_steps
  config.policy.num_candidates = policy_lib.PolicyConfig().num_candidates
  # The acceleration limit of the executed step (`PolicyConfig.max_accel`,
  # off there), in validation and in the aggregation rollouts alike.
  config.policy.max_accel = policy_lib.PolicyConfig().max_accel

  config.progress_bar = True
  return config
