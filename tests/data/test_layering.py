"""The data layer is the bottom layer: it imports nothing else of the
package (the generator, which validates with the simulator, lives in
`cplanner_jax/scenarios/`)."""

import ast
import pathlib

DATA = pathlib.Path(__file__).resolve().parents[2] / 'cplanner_jax' / 'data'


def _package_imports(path):
  """The `cplanner_jax...` modules `path` imports, at any depth."""
  tree = ast.parse(path.read_text(), filename=str(path))
  for node in ast.walk(tree):
    if isinstance(node, ast.Import):
      names = [alias.name for alias in node.names]
    elif isinstance(node, ast.ImportFrom) and node.level == 0:
      names = [node.module] if node.module else []
      if node.module == 'cplanner_jax':
        names = [f'cplanner_jax.{alias.name}' for alias in node.names]
    else:
      continue
    yield from (n for n in names if n.split('.')[0] == 'cplanner_jax')


def test_data_imports_nothing_above_it():
  modules = sorted(DATA.rglob('*.py'))
  assert len(modules) > 5
  above = {f'{path.relative_to(DATA.parent)}: {name}'
           for path in modules for name in _package_imports(path)
           if not (name == 'cplanner_jax.data' or
                   name.startswith('cplanner_jax.data.'))}
  assert not above, sorted(above)
