"""`make demo`: the trained demo planner in closed loop, end to end.

    python -m cplanner_jax.demo [--num-scenarios 48] [--out out/demo]

1. Generates a validation split of the embedded scenario suite (WOMD
   tf.Example shards, `cplanner_jax/configs/suite.py`), once; later runs
   reuse it.
2. Evaluates in closed loop (`configs/evaluate.py`, IDM agents): the
   expert, constant velocity, the committed demo checkpoints
   (`checkpoints/demo`: ConsistencyPlanner, one step; `checkpoints/demo_mlp`:
   the MLP-decoder baseline, both trained by `configs/demo.py` on the
   generated training split), and the expert against log replay (the
   suite's clean reference).
3. Times one planning step of the demo planner: one-step consistency
   against DPM-Solver++ in 10 steps (the same network size; untrained
   weights, which do not change the time).
4. Renders the consistency planner's first scenario to a video.

Prints the closed-loop table and the latency table; leaves the evaluator's
outputs under `--out/eval/<run>/` and the video under `--out/video/`.
"""

from __future__ import annotations

import argparse
import pathlib
import sys

from cplanner_jax import evaluation
from cplanner_jax.configs import evaluate as evaluate_config
from cplanner_jax.scenarios import generate

ROOT = pathlib.Path(__file__).resolve().parents[1]
CHECKPOINTS = ROOT / 'checkpoints'

# (run name, ego policy, sim agents, checkpoint or ''). The expert against
# log replay is the suite's guaranteed-clean reference (0 % OR and CR by
# construction); constant velocity is the naive baseline the suite must
# fail often.
RUNS = (
    ('expert_log', 'expert', 'log', ''),
    ('expert', 'expert', 'idm', ''),
    ('constant_velocity', 'constant_velocity', 'idm', ''),
    ('mlp_decoder', 'mlp', 'idm', 'demo_mlp'),
    ('consistency', 'consistency', 'idm', 'demo'),
)
VIDEO_RUN = 'consistency'


def evaluate_runs(data: str, out: pathlib.Path, batch_size: int,
                  runs=RUNS, checkpoints: pathlib.Path = CHECKPOINTS
                  ) -> dict:
  """{run name: summary} of the closed-loop runs (a learned run whose
  checkpoint is absent is skipped with a note)."""
  summaries = {}
  for name, policy, agents, checkpoint in runs:
    config = evaluate_config.get_config()
    config.data.path = data
    config.policy.name = policy
    config.policy.label = name
    config.sim.agents = agents
    config.batch_size = batch_size
    config.progress_bar = False
    config.output_dir = str(out / 'eval' / name)
    if checkpoint:
      path = checkpoints / checkpoint
      if not path.exists():
        print(f'\nskipping {name}: no checkpoint at {path}')
        continue
      config.policy.checkpoint = str(path)
    config.save_trajectories = name == VIDEO_RUN
    print(f'\nclosed-loop evaluation: {name} ego, {agents} agents')
    summaries[f'{name} ({agents})'] = evaluation.evaluate(config)
  return summaries


def latency_table(checkpoint: pathlib.Path, runs: int = 20) -> list[dict]:
  """Median ms of one fused planning step (batch 1) of the demo planner's
  size: consistency in 1 step against DPM-Solver++ in 10."""
  import jax  # pylint: disable=g-import-not-at-top
  import jax.numpy as jnp  # pylint: disable=g-import-not-at-top

  from cplanner_jax import tokenize  # pylint: disable=g-import-not-at-top
  from cplanner_jax.models import example_observation, make_planner  # pylint: disable=g-import-not-at-top
  from cplanner_jax.planning import PolicyConfig  # pylint: disable=g-import-not-at-top
  from cplanner_jax.planning import checkpoint as checkpoint_lib  # pylint: disable=g-import-not-at-top
  from cplanner_jax.planning import latency  # pylint: disable=g-import-not-at-top
  from cplanner_jax.sim import env  # pylint: disable=g-import-not-at-top
  from cplanner_jax.sim.config import PROTOCOL  # pylint: disable=g-import-not-at-top

  loaded, _, train_config = checkpoint_lib.load_planner(checkpoint)
  tokenizer = loaded.tokenizer
  generative_config = checkpoint_lib.generative_config(train_config)
  scenario, _ = generate.generate_one('cruise', 'validation', 0, 0,
                                      generate.load_config())
  batch = lambda tree: jax.tree.map(lambda a: jnp.asarray(a)[None], tree)
  states = batch(env.reset(scenario, PROTOCOL))
  statics = batch(tokenize.build_static(scenario, tokenizer))
  rows = []
  for label, kind, steps in (('consistency, 1 step', 'consistency', 1),
                             ('diffusion, DPM-Solver++ 10 steps',
                              'diffusion', 10)):
    planner_config = train_config.planner.copy_and_resolve_references()
    planner_config.kind = kind
    planner = make_planner(planner_config, tokenizer)
    params = jax.jit(planner.init)(
        jax.random.key(0), example_observation((1,), tokenizer))['params']
    step = latency.make_step_fn(planner, PolicyConfig(steps=steps),
                                generative_config, tokenizer)
    rows.append({'sampler': label, 'decoder_calls': steps,
                 'median_ms': latency.median_ms(
                     step, (params, states, statics, jax.random.key(1)),
                     runs)})
  return rows


def format_latency(rows: list[dict]) -> str:
  base = rows[0]['median_ms']
  lines = ['| sampler (demo planner, batch 1) | decoder calls | step ms | '
           '/ one-step |', '|---|---|---|---|']
  for r in rows:
    lines.append(f"| {r['sampler']} | {r['decoder_calls']} | "
                 f"{r['median_ms']:.2f} | {r['median_ms'] / base:.2f} |")
  return '\n'.join(lines)


def run(num_scenarios: int, out: pathlib.Path, workers: int,
        batch_size: int, runs=RUNS, checkpoints: pathlib.Path = CHECKPOINTS,
        latency_runs: int = 20, video: bool = True) -> dict:
  """Generates (if needed), evaluates, times and renders; returns
  {'summaries', 'latency', 'video'}."""
  data = generate.ensure_split('validation', num_scenarios, 0,
                               out / 'validation', workers=workers)
  summaries = evaluate_runs(data, out, batch_size, runs, checkpoints)
  rows = [(name, summary['all']) for name, summary in summaries.items()]
  print('\nembedded suite, validation split, all episodes:')
  print(evaluation.format_table(rows))

  result = {'summaries': summaries, 'latency': None, 'video': None}
  demo_checkpoint = checkpoints / 'demo'
  if latency_runs and demo_checkpoint.exists():
    result['latency'] = latency_table(demo_checkpoint, latency_runs)
    print('\none planning step (jitted, median of '
          f'{latency_runs} runs, this machine):')
    print(format_latency(result['latency']))
  if video and (out / 'eval' / VIDEO_RUN / 'trajectories').is_dir():
    from cplanner_jax.visualize import rollout  # pylint: disable=g-import-not-at-top
    rendered = rollout.render(out / 'eval' / VIDEO_RUN, data, out / 'video')
    result['video'] = rendered['video']
    print(f"\nwrote {rendered['video']} ({rendered['frames']} frames, "
          f"rendered at {rendered['frames_per_s']:.0f} frames/s)")
  return result


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(prog='python -m cplanner_jax.demo',
                                   description=__doc__.splitlines()[0])
  parser.add_argument('--num-scenarios', type=int, default=48)
  parser.add_argument('--out', type=pathlib.Path, default=pathlib.Path(
      'out/demo'))
  parser.add_argument('--workers', type=int, default=2)
  parser.add_argument('--batch-size', type=int, default=16)
  args = parser.parse_args(argv)
  run(args.num_scenarios, args.out, args.workers, args.batch_size)
  return 0


if __name__ == '__main__':
  sys.exit(main())
