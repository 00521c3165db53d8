"""Shared pieces of the training tests."""

import json
import os
import pathlib
import subprocess
import sys

import numpy as np

from cplanner_jax.configs import training
from cplanner_jax.models import actions
from cplanner_jax.tokenize import TokenizerConfig
from cplanner_jax.train import trainer

NUM_SCENARIOS = 12

# Runs the trainer on a config given as JSON, then saves the final params
# (`params.npz`) and loss; a subprocess so that device counts and process
# counts can differ from the test process.
RUN_SCRIPT = '''
import json, sys
import jax
import ml_collections
import numpy as np
config = ml_collections.ConfigDict(json.loads(sys.argv[1]))
workdir = sys.argv[2]
from cplanner_jax.cli import initialize_distributed
initialize_distributed()
from cplanner_jax.train import trainer
last = trainer.train(config, workdir)
from cplanner_jax.planning import checkpoint as checkpoints
# Orbax restores collectively: every process loads, process 0 writes.
_, params, _ = checkpoints.load_planner(workdir)
if jax.process_index() == 0:
  leaves = jax.tree_util.tree_leaves_with_path(params)
  np.savez(workdir + '/params.npz', **{
      jax.tree_util.keystr(p): np.asarray(v) for p, v in leaves})
  json.dump({'loss': last.get('loss'), 'devices': jax.device_count()},
            open(workdir + '/result.json', 'w'))
'''


def sample_config(config):
  """The samples of a training config, its `tokenizer` and
  `planner.action` converted as `Trainer.__init__` converts them."""
  return trainer.sample_config(
      config.data, TokenizerConfig.from_config(config.tokenizer),
      actions.ActionSpace.from_config(config.planner.action))


def tiny_config(train_path: str, tfds_dir: str, kind: str = 'consistency'):
  config = training.get_config(kind, 'tiny')
  config.data.train_path = train_path
  config.data.tfds_dir = tfds_dir
  config.data.frames_per_scenario = 2
  # Log replay and perturbed starts only: aggregation (on by default) would
  # compile a closed-loop rollout into every trainer test's step;
  # tests/train/test_samples.py trains with it.
  config.data.aggregation.frames = 0
  config.data.read_threads = 1
  config.validation.path = train_path
  config.validation.num_scenarios = 2
  config.validation.chunk_size = 2
  config.batch_size = 4
  config.num_train_steps = 4
  config.eval_every = 4
  config.checkpoint_every = 2
  config.log_every = 1
  config.optimizer.learning_rate = 1e-2
  config.ema_decay = 0.5
  config.progress_bar = False
  return config


def run_command(config, workdir) -> list[str]:
  return [sys.executable, '-c', RUN_SCRIPT, config.to_json(), str(workdir)]


def run(config, workdir, env, timeout=600):
  done = subprocess.run(run_command(config, workdir), env=env,
                        capture_output=True, text=True, timeout=timeout)
  assert done.returncode == 0, done.stderr[-4000:]
  return load_result(workdir)


def load_result(workdir):
  workdir = pathlib.Path(workdir)
  params = dict(np.load(workdir / 'params.npz'))
  result = json.loads((workdir / 'result.json').read_text())
  return params, result


def subprocess_env(compile_cache) -> dict:
  """The environment of a trainer subprocess: CPU, sharing the session's
  persistent compilation cache."""
  env = dict(os.environ)
  env['JAX_COMPILATION_CACHE_DIR'] = str(compile_cache)
  env['JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS'] = '0'
  env['JAX_PLATFORMS'] = 'cpu'
  return env
