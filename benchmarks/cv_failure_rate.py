"""Does the suite discriminate? Closed-loop failure rates of simple SDC
policies against IDM agents on generated validation scenarios.

    .venv/bin/python benchmarks/cv_failure_rate.py [--num 64]
        [--data 'DIR/validation.tfrecord@K'] [--batch 8]

docs/SCENARIOS.md's target: the constant-velocity SDC with IDM agents fails
in >= 30 % of validation episodes, where failing is a collision or
off-road at any scored step, or a progress ratio under 50 % (issue 12: a
stopped start that never moves fails). Also reports the expert (log) SDC against IDM agents and against
log replay (the latter is 0 % by construction of the suite). Every row runs
the evaluator's own batch rollout under the planning protocol
(`sim.config.PROTOCOL`), except the rows labelled 'waymax env' (upstream
Waymax's environment: invalidate_on_end off, objects entering from the log).
Prints a table (overall and per family) and writes
benchmarks/results/cv_failure_rate.json.
"""

import argparse
import collections
import dataclasses
import pathlib
import sys

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks._results import write_results  # noqa: E402

from cplanner_jax import evaluation  # noqa: E402
from cplanner_jax.data import datatypes, reader  # noqa: E402
from cplanner_jax.scenarios import generate  # noqa: E402
from cplanner_jax.sim.config import PROTOCOL  # noqa: E402
from cplanner_jax.sim.dynamics import get_dynamics  # noqa: E402

# (SDC policy, setting): the protocol's rows first, then upstream Waymax's
# environment (invalidate_on_end off, objects entering from the log, the
# frame-0 exclusion), labelled as such.
SETTINGS = (
    ('constant_velocity', 'protocol', PROTOCOL),
    ('expert', 'protocol', PROTOCOL),
    ('expert', 'protocol, log replay',
     dataclasses.replace(PROTOCOL, agents='log')),
    ('constant_velocity', 'waymax env',
     dataclasses.replace(PROTOCOL, environment='waymax')),
    ('expert', 'waymax env',
     dataclasses.replace(PROTOCOL, environment='waymax')),
)


# An episode whose progress ratio stays under this fails.
STALLED_PROGRESS = 0.5


def _evaluator(policy_name: str, config) -> evaluation.Evaluator:
  """The evaluator itself (SDC metrics, exact off-road, seed 0): these
  numbers are the evaluator's."""
  return evaluation.Evaluator(config, evaluation.reference_policy(
      policy_name, get_dynamics(config.dynamics)))


def main():
  parser = argparse.ArgumentParser()
  parser.add_argument('--num', type=int, default=64)
  parser.add_argument('--batch', type=int, default=8)
  parser.add_argument('--workers', type=int, default=2)
  parser.add_argument('--data', default=None)
  parser.add_argument('--seed', type=int, default=0,
                      help='suite seed of the generated validation split')
  parser.add_argument('--out', default=str(ROOT / 'benchmarks' / 'results' /
                                           'cv_failure_rate.json'))
  args = parser.parse_args()
  if args.data:
    scenarios = list(reader.read_scenarios(args.data))[:args.num]
  else:
    config = generate.load_config()
    scenarios = [s for s, _ in generate.generate('validation', args.num,
                                                 args.seed, config,
                                                 args.workers)]
  fams = [generate.family_of(s.id) or 'unknown' for s in scenarios]
  n = len(scenarios) - len(scenarios) % args.batch
  scenarios, fams = scenarios[:n], fams[:n]
  rows = {}
  for policy_name, setting, config in SETTINGS:
    evaluator = _evaluator(policy_name, config)
    col, off, prog = [], [], []
    kept, logged = 0, 0  # non-SDC objects simulated / logged at frame 50
    for k in range(0, n, args.batch):
      batch = datatypes.stack_scenarios(scenarios[k:k + args.batch])
      out = evaluator.run(batch, np.arange(k, k + args.batch))
      col.extend(np.asarray(out['episode'].collision).tolist())
      off.extend(np.asarray(out['episode'].off_road).tolist())
      prog.extend(np.asarray(out['episode'].progress).tolist())
      others = ~np.asarray(batch.object_metadata.is_sdc)
      kept += int((np.asarray(out['trajectory']['valid'])[..., 50]
                   & others).sum())
      logged += int((np.asarray(batch.log_trajectory.valid)[..., 50]
                     & others).sum())
    col, off = np.array(col), np.array(off)
    stalled = np.array(prog) < STALLED_PROGRESS
    fail = col | off | stalled
    per_family = collections.defaultdict(list)
    for f, x in zip(fams, fail):
      per_family[f].append(bool(x))
    rows[f'{policy_name}, {config.agents} agents ({setting})'] = {
        'setting': config.describe(),
        'collision': float(col.mean()), 'off_road': float(off.mean()),
        'stalled': float(stalled.mean()),
        'failure': float(fail.mean()),
        'objects_at_frame_50': {'simulated': kept, 'logged': logged},
        'per_family_failure': {f: float(np.mean(v))
                               for f, v in sorted(per_family.items())}}
  print(f'| SDC policy, agents, setting (n={n}) | collision | off-road | '
        'progress < 50 % | failure | objects at frame 50, simulated / '
        'logged |')
  print('|---|---|---|---|---|---|')
  for name, r in rows.items():
    at50 = r['objects_at_frame_50']
    print(f"| {name} | {r['collision']:.1%} | {r['off_road']:.1%} | "
          f"{r['stalled']:.1%} | {r['failure']:.1%} | "
          f"{at50['simulated']:,} / "
          f"{at50['logged']:,} |")
  print()
  families = sorted({f for f in fams})
  print('| family | ' + ' | '.join(rows) + ' |')
  print('|---|' + '---|' * len(rows))
  for f in families:
    print(f'| {f} (n={fams.count(f)}) | ' + ' | '.join(
        f"{r['per_family_failure'][f]:.0%}" for r in rows.values()) + ' |')
  write_results(args.out, {'num_scenarios': n, 'rows': rows})


if __name__ == '__main__':
  main()
