"""The evaluator's package imports no layer above it: not the command line
(`cplanner_jax.evaluate`), not the trainer, the demo or the visualiser;
its modules import one another without a circle."""

import ast
import pathlib
import subprocess
import sys

import cplanner_jax

PACKAGE = pathlib.Path(cplanner_jax.__file__).parent
ABOVE = ('cplanner_jax.evaluate', 'cplanner_jax.train', 'cplanner_jax.demo',
         'cplanner_jax.visualize')


def _imports(path: pathlib.Path) -> set[str]:
  """The `cplanner_jax` modules a source file imports (anywhere in it)."""
  out = set()
  for node in ast.walk(ast.parse(path.read_text())):
    if isinstance(node, ast.Import):
      out |= {a.name for a in node.names}
    elif isinstance(node, ast.ImportFrom) and node.module:
      out.add(node.module)
      out |= {f'{node.module}.{a.name}' for a in node.names}
  return {name for name in out if name.startswith('cplanner_jax')}


def _evaluation_modules() -> dict[str, set[str]]:
  return {f'cplanner_jax.evaluation.{p.stem}': _imports(p)
          for p in (PACKAGE / 'evaluation').glob('*.py')
          if p.stem != '__init__'}


def test_no_evaluation_module_imports_a_layer_above():
  modules = _evaluation_modules()
  assert 'cplanner_jax.evaluation.evaluator' in modules
  for module, imported in modules.items():
    above = sorted(name for name in imported
                   if any(name == a or name.startswith(a + '.')
                          for a in ABOVE))
    assert not above, (module, above)


def test_the_evaluation_modules_import_one_another_without_a_circle():
  modules = _evaluation_modules()
  graph = {m: {n for n in imported if n in modules and n != m}
           for m, imported in modules.items()}
  done, visiting = set(), []

  def visit(module):
    assert module not in visiting, f'import circle: {visiting + [module]}'
    if module in done:
      return
    visiting.append(module)
    for other in graph[module]:
      visit(other)
    visiting.pop()
    done.add(module)

  for module in graph:
    visit(module)


def test_the_registry_imports_nothing_of_the_package():
  imported = _imports(PACKAGE / 'methods.py')
  assert imported == set(), imported


def test_importing_the_library_does_not_import_the_command_line():
  script = ('import sys\n'
            'import cplanner_jax.evaluation\n'
            'import cplanner_jax.evaluation.reproduce\n'
            'import cplanner_jax.train.trainer\n'
            'import cplanner_jax.demo\n'
            'assert "cplanner_jax.evaluate" not in sys.modules, sorted(\n'
            '    m for m in sys.modules if m.startswith("cplanner_jax"))\n'
            'print("LAYERS_OK")\n')
  done = subprocess.run([sys.executable, '-c', script], capture_output=True,
                        text=True, timeout=300, check=False,
                        cwd=PACKAGE.parent)
  assert done.returncode == 0, done.stderr[-3000:]
  assert 'LAYERS_OK' in done.stdout
