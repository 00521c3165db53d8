"""The package's structure, read from its own source: layers, sizes, citations.

The layering (bottom first) is the one `docs/development.md` draws: data flows
one way, so a module imports only from its own layer or those below it.
"""

import ast
import pathlib
import re

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PACKAGE = ROOT / 'cplanner_jax'

# Bottom first. Modules of one entry may import each other; an import from a
# later entry is an import running up a layer.
LAYERS = (
    # Small utilities, and the method registry (`methods`), which names every
    # ego policy for models, planning, training and evaluation alike.
    ('config_files', 'cli', 'sharding', 'methods'),
    ('data',),
    ('sim',),
    ('scenarios',),
    ('tokenize',),
    ('generative',),
    ('models',),
    ('planning',),
    ('evaluation',),
    ('train', 'visualize'),
    # The package's ml_collections defaults, built from the frozen
    # dataclasses of every layer below (the padding, the protocol, the
    # tokenizer, the generative core, the action space, the sampler, the
    # training samples); only the command lines read them.
    ('configs',),
    ('evaluate', 'demo', 'model_summary'),  # command lines
)
MAX_SOURCE_LINES = 700


def _top_level_name(path: pathlib.Path) -> str:
  parts = path.relative_to(PACKAGE).parts
  return parts[0] if len(parts) > 1 else parts[0].removesuffix('.py')


def _imported_units(path: pathlib.Path) -> set[str]:
  """The package's top-level units that `path` imports (absolute imports)."""
  units = set()
  for node in ast.walk(ast.parse(path.read_text(), str(path))):
    names = []
    if isinstance(node, ast.Import):
      names = [alias.name for alias in node.names]
    elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
      names = [node.module]
      if node.module == 'cplanner_jax':
        names = [f'cplanner_jax.{alias.name}' for alias in node.names]
    units.update(n.split('.')[1] for n in names
                 if n.startswith('cplanner_jax.'))
  return units


def _sources():
  return sorted(p for p in PACKAGE.rglob('*.py') if p.name != '__init__.py'
                or p.parent != PACKAGE)


def _layer_of():
  return {unit: i for i, layer in enumerate(LAYERS) for unit in layer}


def test_every_unit_has_a_layer():
  layer_of = _layer_of()
  units = {_top_level_name(p) for p in _sources()} - {'__init__', '__main__'}
  assert units - set(layer_of) == set(), (
      'new top-level units need a place in LAYERS (and docs/development.md)')


def test_no_import_runs_up_a_layer():
  layer_of = _layer_of()
  upward = []
  for path in _sources():
    unit = _top_level_name(path)
    if unit not in layer_of:
      continue
    for target in _imported_units(path):
      if target != unit and layer_of.get(target, -1) > layer_of[unit]:
        upward.append(f'{path.relative_to(ROOT)} imports {target}')
  assert upward == []


def test_no_source_file_is_over_the_size_limit():
  long_files = {str(p.relative_to(ROOT)): n for p in _sources()
                if (n := len(p.read_text().splitlines())) > MAX_SOURCE_LINES}
  assert long_files == {}


_CITATION = re.compile(r'\bdocs/[\w./-]+?\.(?:md|json)\b')


@pytest.mark.parametrize('pattern', ['cplanner_jax/**/*.py', 'configs/*.py',
                                     'benchmarks/*.py', 'launch/**/*',
                                     'README.md', 'docs/**/*.md',
                                     'CHANGELOG.md', 'Makefile'])
def test_every_cited_document_is_in_the_repository(pattern):
  missing = set()
  for path in ROOT.glob(pattern):
    if not path.is_file():
      continue
    for cited in _CITATION.findall(path.read_text(errors='replace')):
      if not (ROOT / cited).exists():
        missing.add(f'{path.relative_to(ROOT)}: {cited}')
  assert missing == set()


def test_nothing_cites_files_outside_the_repository():
  outside = []
  for path in [*PACKAGE.rglob('*.py'), ROOT / 'README.md',
               *ROOT.glob('docs/**/*.md')]:
    if '../shared' in path.read_text():
      outside.append(str(path.relative_to(ROOT)))
  assert outside == []


def test_the_readme_is_short():
  assert len((ROOT / 'README.md').read_text().splitlines()) <= 250
