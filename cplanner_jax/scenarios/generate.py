"""Generates the embedded scenario suite as sharded WOMD tf.Example records.

    python -m cplanner_jax.scenarios.generate --split train|validation|test \
        --num-scenarios N --seed S --out DIR [--shards K] [--workers W] \
        [--config configs/suite.py] [--overwrite]

Scenario `i` of a split is a pure function of (config version, split, seed,
i): its generator is seeded from `SeedSequence([version hash, split code,
seed, i, attempt])`, so splits draw disjoint seed streams, results do not
depend on the number of workers, and the same arguments give byte-identical
shards. Its family follows a smooth weighted round robin over the config's
family mix (`family_weights`, keyed by the names in
`families.registry.REGISTRY`; exact proportions in every prefix); its mode
(the expert's
decision) is drawn from a separate stream so that it does not perturb the
scene. Each candidate is validated with the simulator's metrics
(`validate.py`), and must carry at least `config.min_num_objects` objects; it
is resampled (attempt + 1) until it passes, and the manifest records the
rejection rate per family. A candidate whose build, assembly or validation
raises is resampled the same way (its scene alone, never the run), and the
manifest lists each such exception by scenario index ('candidate_errors');
`config.max_attempts` failures in a row end the run with an error.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing
import os
import pathlib
import sys
import time
from typing import Iterator

import numpy as np
import tqdm

from cplanner_jax import config_files
from cplanner_jax.data import datatypes
from cplanner_jax.scenarios import assemble, families

SPLITS = {'train': 0, 'validation': 1, 'test': 2}
SUITE_CONFIG = 'suite'  # cplanner_jax.configs.suite (config_files.load)
MANIFEST = 'manifest.json'


def load_config(path=None):
  """`get_config()` of a suite config file (default: the package's).

  Raises:
    FileNotFoundError: no such config.
    ValueError: it has no `get_config()`, or its `family_weights` name an
      unregistered family or a weight below 0 (naming the file and field).
  """
  config = config_files.load(path or SUITE_CONFIG)
  where = os.fspath(path) if path else f'cplanner_jax/configs/{SUITE_CONFIG}.py'
  families.check_weights(dict(config.family_weights),
                         source=f'suite config {where}')
  return config


def _version_word(version: str) -> int:
  return int.from_bytes(hashlib.sha256(version.encode()).digest()[:4], 'big')


def family_schedule(weights: dict, num: int) -> list[str]:
  """Smooth weighted round robin: deterministic, proportional prefixes.

  The families take turns in registry order (`families.FAMILIES`).
  """
  families.check_weights(weights)
  names = [f for f in families.FAMILIES if weights.get(f, 0) > 0]
  w = np.array([float(weights[f]) for f in names])
  current = np.zeros(len(names))
  out = []
  for _ in range(num):
    current += w
    k = int(np.argmax(current))
    current[k] -= w.sum()
    out.append(names[k])
  return out


def scenario_rngs(version: str, split: str, seed: int, index: int,
                  attempt: int):
  """(scene generator, mode generator) of one candidate."""
  base = [_version_word(version), SPLITS[split], seed, index]
  scene = np.random.default_rng(np.random.SeedSequence(base + [attempt]))
  mode = np.random.default_rng(np.random.SeedSequence(base + [2**31]))
  return scene, mode


def scenario_id(split: str, seed: int, index: int, family: str) -> str:
  """E.g. 'gen-va-0-17-ul': split, seed, index and family code."""
  return f'gen-{split[:2]}-{seed}-{index}-{families.BY_NAME[family].code}'


def family_of(scenario_id_str: str) -> str | None:
  """The family of a generated scenario id (None for other ids)."""
  code = scenario_id_str.rsplit('-', 1)[-1]
  by_code = {f.code: f.name for f in families.REGISTRY}
  return by_code.get(code) if scenario_id_str.startswith('gen-') else None


def _error_text(error: Exception) -> str:
  """`'Type: message'` of a candidate's exception, for the manifest."""
  return f'{type(error).__name__}: {error}'[:300]


def generate_one(family: str, split: str, seed: int, index: int, config,
                 mode: str | None = None, validate_fn=None):
  """Generates one validated scenario.

  Every candidate that fails is resampled from the next attempt of this
  scenario's own stream, up to `config.max_attempts`: one the validator or
  the object count rejects, one whose build, assembly or validation refuses
  it with a ValueError (the generator's own refusals, e.g. the SDC leaves
  its route), and one that raises any other exception (so that one rare
  geometry failure cannot end a long suite run; `errors` keeps its text).

  Returns:
    `(scenario, info)` with info keys index, family, mode, attempts,
    rejections (reason -> count; a ValueError's reason is its stage and
    message, another exception's its stage and type) and errors (one
    `{'attempt', 'stage', 'error'}` per non-ValueError exception).
  Raises:
    RuntimeError: `config.max_attempts` candidates in a row failed (chained
      to the last exception, if any).
  """
  if validate_fn is None:
    from cplanner_jax.scenarios import validate as validate_lib
    validate_fn = validate_lib.score
  padding = datatypes.PaddingConfig.from_section(config)
  rejections, errors = {}, []
  last_error = None

  def reject(reason):
    rejections[reason] = rejections.get(reason, 0) + 1

  for attempt in range(config.max_attempts):
    rng, mode_rng = scenario_rngs(config.version, split, seed, index, attempt)
    chosen = mode or families.MODES[family][int(mode_rng.integers(
        len(families.MODES[family])))]
    stage = 'build'
    try:
      scene = families.build(family, rng, chosen)
      stage = 'assemble'
      out = assemble.rollout_scene(scene)
      scenario = assemble.to_scenario(scene, out,
                                      scenario_id(split, seed, index, family),
                                      rng,
                                      padding)
      num_objects = int(np.asarray(scenario.log_trajectory.valid).any(1).sum())
      if num_objects < config.min_num_objects:
        reject('too_few_objects')
        continue
      stage = 'validate'
      verdict = validate_fn(scenario)
    except ValueError as e:  # a refusal, e.g. the SDC leaves its route
      last_error = e
      reject(f'{stage}:' + str(e).split(';')[0][:40])
      continue
    except Exception as e:  # pylint: disable=broad-except
      last_error = e
      reject(f'{stage}:{type(e).__name__}')
      errors.append({'attempt': attempt, 'stage': stage,
                     'error': _error_text(e)})
      continue
    if verdict.ok:
      return scenario, {'index': index, 'family': family, 'mode': chosen,
                        'attempts': attempt + 1, 'rejections': rejections,
                        'errors': errors}
    reject(verdict.reason)
  last = (f'; last error: {_error_text(last_error)}' if last_error is not None
          else '')
  raise RuntimeError(
      f'{family} scenario {index} of split {split} (seed {seed}) was '
      f'rejected {config.max_attempts} times in a row (config.max_attempts): '
      f'{rejections}{last}') from last_error


_WORKER = {}


def _init_worker(config_dict):
  import ml_collections
  _WORKER['config'] = ml_collections.ConfigDict(config_dict)


def _work(job):
  family, split, seed, index = job
  return generate_one(family, split, seed, index, _WORKER['config'])


def generate(split: str, num_scenarios: int, seed: int, config,
             workers: int = 1, start: int = 0) -> Iterator[tuple]:
  """Yields `(scenario, info)` for indices `start .. start + N - 1` in order."""
  if split not in SPLITS:
    raise ValueError(f'split must be one of {sorted(SPLITS)}, got {split!r}')
  schedule = family_schedule(dict(config.family_weights), start + num_scenarios)
  jobs = [(schedule[i], split, seed, i)
          for i in range(start, start + num_scenarios)]
  if workers <= 1:
    _init_worker(config.to_dict())
    for job in jobs:
      yield _work(job)
    return
  # 'spawn': JAX is not fork-safe; results come back in job order.
  ctx = multiprocessing.get_context('spawn')
  with ctx.Pool(workers, initializer=_init_worker,
                initargs=(config.to_dict(),)) as pool:
    yield from pool.imap(_work, jobs, chunksize=4)


def _check_out_dir(out: pathlib.Path, split: str, overwrite: bool):
  if out.exists() and not out.is_dir():
    raise SystemExit(f'error: --out {out} exists and is not a directory')
  if out.exists():
    existing = sorted(p.name for p in out.iterdir())
    if existing and not overwrite:
      raise SystemExit(
          f'error: --out {out} is not empty ({len(existing)} entries, e.g. '
          f'{existing[0]!r}); pass --overwrite to replace this split\'s '
          f'shards and manifest, or choose an empty directory')
    if overwrite:
      for name in existing:
        if name.startswith(f'{split}.tfrecord-') or name == MANIFEST:
          (out / name).unlink()
  out.mkdir(parents=True, exist_ok=True)


def write_split(split: str, num_scenarios: int, seed: int, out, *,
                shards: int | None = None, workers: int = 2, config=None,
                overwrite: bool = False, progress: bool = False) -> dict:
  """Generates a split into `out`; returns the manifest (also written)."""
  from cplanner_jax.data import writer
  config = config or load_config()
  if num_scenarios < 1:
    raise SystemExit(f'error: --num-scenarios must be >= 1, got '
                     f'{num_scenarios}')
  if seed < 0:
    raise SystemExit(f'error: --seed must be >= 0, got {seed}')
  if workers < 1:
    raise SystemExit(f'error: --workers must be >= 1, got {workers}')
  if shards is None:
    shards = max(1, -(-num_scenarios // config.scenarios_per_shard))
  if not 1 <= shards <= num_scenarios:
    raise SystemExit(f'error: --shards must be in [1, num-scenarios='
                     f'{num_scenarios}], got {shards}')
  out = pathlib.Path(out)
  _check_out_dir(out, split, overwrite)
  infos = []
  started = time.time()
  bar = (tqdm.tqdm(total=num_scenarios, unit='scenario',
                   desc=f'generate {split}') if progress else None)

  def scenarios():
    for scenario, info in generate(split, num_scenarios, seed, config,
                                   workers):
      infos.append(info)
      if bar is not None:
        bar.update(1)
      yield scenario

  try:
    paths = writer.write_sharded(str(out / f'{split}.tfrecord'), scenarios(),
                                 shards)
  finally:
    if bar is not None:
      bar.close()
  manifest = build_manifest(split, seed, config, infos, paths, shards)
  tmp = out / f'.{MANIFEST}.tmp'
  tmp.write_text(json.dumps(manifest, indent=2, sort_keys=True) + '\n')
  os.replace(tmp, out / MANIFEST)
  manifest['_seconds'] = time.time() - started
  return manifest


def build_manifest(split, seed, config, infos, paths, shards) -> dict:
  counts, modes, attempts, rejections, errors = {}, {}, {}, {}, []
  for info in infos:
    errors += [{'index': info['index'], 'family': info['family'], **e}
               for e in info['errors']]
    f = info['family']
    counts[f] = counts.get(f, 0) + 1
    modes.setdefault(f, {})
    modes[f][info['mode']] = modes[f].get(info['mode'], 0) + 1
    attempts[f] = attempts.get(f, 0) + info['attempts']
    for reason, n in info['rejections'].items():
      rejections.setdefault(f, {})
      rejections[f][reason] = rejections[f].get(reason, 0) + n
  return {
      'generator': 'cplanner_jax.scenarios',
      'version': config.version,
      'split': split,
      'seed': seed,
      'num_scenarios': len(infos),
      'num_shards': shards,
      'shards': [os.path.basename(p) for p in paths],
      'record_format': 'tf.Example (WOMD motion)',
      'padding': {'max_num_objects': config.max_num_objects,
                  'max_num_roadgraph_points': config.max_num_roadgraph_points,
                  'num_traffic_lights': config.num_traffic_lights},
      'families': dict(sorted(counts.items())),
      'modes': {f: dict(sorted(m.items())) for f, m in sorted(modes.items())},
      'rejection_rate': {f: round(1.0 - counts[f] / attempts[f], 4)
                         for f in sorted(counts)},
      'rejection_reasons': {f: dict(sorted(r.items()))
                            for f, r in sorted(rejections.items())},
      # Candidates that raised (not a ValueError refusal) and were resampled.
      'candidate_errors': errors,
      'config': json.loads(config.to_json()),
  }


def ensure_split(split: str, num_scenarios: int, seed: int, out, *,
                 workers: int = 2, config=None) -> str:
  """The reader spec of `split`'s `num_scenarios` scenarios of seed `seed`
  in `out`, generated there (with a progress bar) unless `out` already
  holds them: its manifest is this suite version's, of that split, size and
  seed, and every shard it lists is on disk. This split's stale shards and
  manifest in `out` are replaced; nothing else there is touched."""
  config = config or load_config()
  out = pathlib.Path(out)
  if _holds_split(out, split, num_scenarios, seed, config.version):
    print(f'reusing {num_scenarios} generated scenarios in {out}')
  else:
    print(f'generating {num_scenarios} {split} scenarios into {out} (suite '
          f'{config.version}, seed {seed}, {workers} workers)')
    write_split(split, num_scenarios, seed, out, workers=workers,
                config=config, overwrite=True, progress=True)
  return str(out / f'{split}.tfrecord*')


def _holds_split(out: pathlib.Path, split: str, num_scenarios: int,
                 seed: int, version: str) -> bool:
  path = out / MANIFEST
  if not path.is_file():
    return False
  manifest = json.loads(path.read_text())
  return (manifest.get('split') == split and
          int(manifest.get('num_scenarios', -1)) == num_scenarios and
          manifest.get('seed') == seed and
          manifest.get('version') == version and
          all((out / shard).is_file() for shard in manifest.get('shards', [])))


def main(argv=None) -> int:
  parser = argparse.ArgumentParser(
      prog='python -m cplanner_jax.scenarios.generate',
      description='Generate the embedded scenario suite (WOMD tf.Example '
                  'TFRecord shards + manifest.json).')
  parser.add_argument('--split', required=True, choices=sorted(SPLITS))
  parser.add_argument('--num-scenarios', required=True, type=int)
  parser.add_argument('--seed', required=True, type=int)
  parser.add_argument('--out', required=True, type=pathlib.Path)
  parser.add_argument('--shards', type=int, default=None,
                      help='default: one per config.scenarios_per_shard')
  parser.add_argument('--workers', type=int, default=2)
  parser.add_argument('--config', type=pathlib.Path, default=None,
                      help='suite config file (default: the package\'s, '
                           'cplanner_jax/configs/suite.py)')
  parser.add_argument('--overwrite', action='store_true',
                      help='replace this split\'s shards and manifest in a '
                           'non-empty --out')
  args = parser.parse_args(argv)
  try:
    config = load_config(args.config)
  except (FileNotFoundError, ValueError) as e:
    parser.error(str(e))
  manifest = write_split(args.split, args.num_scenarios, args.seed, args.out,
                         shards=args.shards, workers=args.workers,
                         config=config, overwrite=args.overwrite,
                         progress=True)
  seconds = manifest.pop('_seconds')
  print(f'wrote {manifest["num_scenarios"]} {args.split} scenarios in '
        f'{manifest["num_shards"]} shards to {args.out} '
        f'({manifest["num_scenarios"] / seconds:.2f} scenarios/s); '
        f'families {manifest["families"]}; rejection rates '
        f'{manifest["rejection_rate"]}')
  return 0


if __name__ == '__main__':
  sys.exit(main())
