"""The package works installed from its wheel, away from the source tree.

An editable install (the development venv) reads everything from the
checkout, so it cannot show that a normal install lacks a file the package
reads at run time (issue 11: `configs/` was read from the source tree). This
test builds the wheel, installs it (not editable) into a fresh virtual
environment and, from a folder outside the checkout, generates a scenario,
tokenizes it and runs the evaluator CLI on it.

The fresh venv gets the project's dependencies (jax, tensorflow-datasets,
...) without a download: after the wheel is installed, a `.pth` file appends
the development venv's site-packages to its `sys.path`. The fresh
site-packages comes first, so the wheel's `cplanner_jax` wins; a `.pth`
line that is a directory only adds that directory (its own `.pth` files,
among them the editable install's finder, are not run), and the script
checks that `cplanner_jax` is imported from the fresh venv and not at all
before the wheel is installed.
"""

import json
import os
import pathlib
import shutil
import subprocess
import sys
import sysconfig

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
# Left out of the copy that is built: the environment, VCS and build leftovers
# (a stale build/lib would put deleted modules into the wheel) and data.
_NOT_SOURCES = shutil.ignore_patterns(
    '.git', '.venv', 'build', '*.egg-info', '__pycache__', '.pytest_cache',
    'out', 'data_cache', '*.tfrecord', '*.tfrecord-*')
_TIMEOUT_S = 600

# Run by the fresh venv's interpreter in a folder outside the checkout:
# argv = source tree, record glob.
_CHECK_SCRIPT = r'''
import json
import pathlib
import sys

prefix = pathlib.Path(sys.prefix).resolve()
source = pathlib.Path(sys.argv[1]).resolve()

import cplanner_jax
import cplanner_jax.configs
import cplanner_jax.configs.evaluate

for module in (cplanner_jax, cplanner_jax.configs.evaluate):
  path = pathlib.Path(module.__file__).resolve()
  assert path.is_relative_to(prefix), (module.__name__, path, prefix)
  assert not path.is_relative_to(source), (module.__name__, path)
# The development venv's editable finder was not loaded.
assert not [m for m in sys.modules if m.startswith('__editable__')]

from cplanner_jax import config_files
# The repository's configs/evaluate.py re-exports the installed default.
assert (config_files.load(source / 'configs' / 'evaluate.py').to_dict() ==
        config_files.load('evaluate').to_dict())

import jax
from cplanner_jax.data import reader
from cplanner_jax.sim import env
from cplanner_jax.tokenize import TokenizerConfig, build_static, slots
from cplanner_jax.tokenize import tokenize

scenario = next(iter(reader.read_scenarios(sys.argv[2])))
config = TokenizerConfig()
static = build_static(scenario, config)
obs = jax.jit(tokenize, static_argnames='config')(
    env.reset(scenario), static, config=config)
mask = obs.mask.tolist()
print(json.dumps({
    'package': str(pathlib.Path(cplanner_jax.__file__).parent),
    'evaluate_config': cplanner_jax.configs.evaluate.__file__,
    'tokens': list(obs.tokens.shape),
    'num_valid': {k: sum(mask[s]) for k, s in slots(config).items()},
}))
'''


def _env() -> dict:
  """The environment without anything that would point into the checkout."""
  return {k: v for k, v in os.environ.items()
          if k not in ('PYTHONPATH', 'PYTHONHOME', 'VIRTUAL_ENV')}


def _run(args, cwd, **kwargs) -> subprocess.CompletedProcess:
  result = subprocess.run([str(a) for a in args], cwd=cwd, env=_env(),
                          capture_output=True, text=True, timeout=_TIMEOUT_S,
                          check=False, **kwargs)
  assert result.returncode == 0, (
      f'{args} failed ({result.returncode}):\n{result.stdout[-3000:]}\n'
      f'{result.stderr[-3000:]}')
  return result


def _build_wheel(out: pathlib.Path) -> pathlib.Path:
  """The project's wheel, built offline from a clean copy of the checkout."""
  source = out / 'source'
  shutil.copytree(ROOT, source, ignore=_NOT_SOURCES)
  _run([sys.executable, '-m', 'pip', 'wheel', '--no-deps',
        '--no-build-isolation', '--no-index', '-w', out / 'dist', source],
       cwd=out)
  (wheel,) = (out / 'dist').glob('cplanner_jax-*.whl')
  return wheel


def _site_packages(python) -> list[str]:
  """`python`'s purelib and platlib folders (the same one on most systems)."""
  code = ('import json, sysconfig; p = sysconfig.get_paths(); '
          'print(json.dumps(sorted({p["purelib"], p["platlib"]})))')
  return json.loads(_run([python, '-c', code], cwd='/').stdout)


@pytest.mark.slow
def test_wheel_runs_outside_the_source_tree(tmp_path):
  wheel = _build_wheel(tmp_path / 'build')
  venv = tmp_path / 'venv'
  # No pip inside: the development venv's pip installs into it (`--python`).
  _run([sys.executable, '-m', 'venv', '--without-pip', venv], cwd=tmp_path)
  python = venv / 'bin' / 'python'
  work = tmp_path / 'work'
  work.mkdir()

  not_yet = subprocess.run([str(python), '-c', 'import cplanner_jax'],
                           cwd=work, env=_env(), capture_output=True,
                           text=True, timeout=_TIMEOUT_S, check=False)
  assert not_yet.returncode != 0 and 'ModuleNotFoundError' in not_yet.stderr

  # Installed before the .pth exists, so that pip sees no other
  # cplanner_jax (the development venv's editable one) and installs the wheel.
  _run([sys.executable, '-m', 'pip', '--python', python, 'install',
        '--no-deps', '--no-index', wheel], cwd=work)
  fresh = _site_packages(python)
  outer = [p for p in (sysconfig.get_paths()['purelib'],
                       sysconfig.get_paths()['platlib'])
           if p not in fresh]
  assert outer, 'the test must run in a venv other than the fresh one'
  (pathlib.Path(fresh[0]) / '_dev_dependencies.pth').write_text(
      '\n'.join(dict.fromkeys(outer)) + '\n')

  # One scenario with the project's generator (its CLI).
  _run([python, '-m', 'cplanner_jax.scenarios.generate', '--split',
        'validation', '--num-scenarios', '1', '--seed', '0', '--out',
        work / 'data', '--workers', '1'], cwd=work)
  records = str(work / 'data' / 'validation.tfrecord*')

  script = work / 'check_installed.py'
  script.write_text(_CHECK_SCRIPT)
  report = json.loads(
      _run([python, script, ROOT, records], cwd=work).stdout.splitlines()[-1])
  package = pathlib.Path(report['package'])
  assert package.is_relative_to(venv.resolve()), report
  assert report['tokens'] == [188, 6]
  assert report['num_valid']['ego'] == 1
  assert report['num_valid']['road'] > 0 and report['num_valid']['route'] > 0
  assert report['num_valid']['neighbours'] > 0

  # The evaluator CLI with the installed package's own config file.
  config = pathlib.Path(report['evaluate_config']).resolve()
  assert config == package / 'configs' / 'evaluate.py'
  _run([python, '-m', 'cplanner_jax.evaluate', f'--config={config}',
        f'--config.data.path={records}', '--config.data.max_scenarios=1',
        '--config.batch_size=1', '--config.progress_bar=False',
        '--config.sim.num_steps=10', f'--config.output_dir={work / "eval"}'],
       cwd=work)
  summary = json.loads((work / 'eval' / 'summary.json').read_text())
  assert summary['num_scenarios'] == 1 and summary['num_failed'] == 0, summary
  (row,) = (work / 'eval' / 'per_scenario.jsonl').read_text().splitlines()
  # Split 'validation', seed 0, index 0.
  assert json.loads(row)['scenario_id'].startswith('gen-va-0-0-')
