"""Loading `ml_collections` configs: the package's defaults or a user's file.

The defaults live in the package, `cplanner_jax.configs.<name>` (one
`get_config()` each), so an installed package has them; the repository's
`configs/<name>.py` re-export them for `--config configs/<name>.py` command
lines (absl's `config_flags`). Programs that take a config argument (the
generator's `--config`) resolve it through `load`: a bare name ('suite' or
'suite.py') is the package's module, anything else a file path.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib
import importlib.util
import os
import pathlib
import pkgutil
import types
import typing
from typing import Any

import ml_collections

PACKAGE = 'cplanner_jax.configs'


def _defines_get_config(path: str) -> bool:
  """Whether the module at `path` defines a top-level `get_config`."""
  tree = ast.parse(pathlib.Path(path).read_text(), path)
  return any(isinstance(node, ast.FunctionDef) and node.name == 'get_config'
             for node in tree.body)


def names() -> tuple[str, ...]:
  """The package's configs: its modules with a `get_config()` ('evaluate',
  'suite', 'tokenizer', ...).

  Read from the source, so that listing them imports none of them.
  """
  package = importlib.import_module(PACKAGE)
  return tuple(sorted(
      m.name for m in pkgutil.iter_modules(package.__path__)
      if not m.ispkg and _defines_get_config(
          os.path.join(m.module_finder.path, f'{m.name}.py'))))


def _package_name(name_or_path: str | os.PathLike) -> str | None:
  """`name_or_path` as a package config name, or None if it is a path."""
  text = os.fspath(name_or_path)
  # A directory part ('configs/x.py', './x.py') always means a file.
  if os.path.basename(text) != text:
    return None
  stem, suffix = os.path.splitext(text)
  return stem if suffix in ('', '.py') and stem in names() else None


def _file_module(path: pathlib.Path) -> types.ModuleType:
  spec = importlib.util.spec_from_file_location(f'_config_{path.stem}', path)
  module = importlib.util.module_from_spec(spec)
  spec.loader.exec_module(module)
  return module


def load(name_or_path: str | os.PathLike,
         *args) -> ml_collections.ConfigDict:
  """Returns `get_config(*args)` of a package config or of a config file.

  Args:
    name_or_path: a package config name, with or without '.py' ('evaluate',
      'evaluate.py': `cplanner_jax.configs.evaluate`), or a path to a file
      with a `get_config()`.
    *args: passed to `get_config` (e.g. a variant name).

  Raises:
    FileNotFoundError: neither a package config nor an existing file.
    ValueError: the file has no `get_config()`.
  """
  name = _package_name(name_or_path)
  if name is not None:
    module = importlib.import_module(f'{PACKAGE}.{name}')
  else:
    path = pathlib.Path(name_or_path)
    if not path.is_file():
      raise FileNotFoundError(
          f'config {os.fspath(name_or_path)!r}: no such file, nor one of '
          f'the package configs {list(names())} ({PACKAGE})')
    module = _file_module(path)
  if not hasattr(module, 'get_config'):
    raise ValueError(f'config {os.fspath(name_or_path)!r} has no '
                     'get_config()')
  return module.get_config(*args)


def dataclass_from_mapping(cls: type, values: Any, where: str) -> Any:
  """`cls(**values)` from a `ConfigDict` or mapping, or `values` itself if
  it already is a `cls`.

  Unknown keys raise a ValueError naming `where` (e.g. 'config.sim'), the
  keys and the known fields, so a typo in a config file is not silently
  ignored.
  """
  if isinstance(values, cls):
    return values
  values = dict(values.to_dict() if hasattr(values, 'to_dict') else values)
  known = {f.name for f in dataclasses.fields(cls)}
  unknown = sorted(set(values) - known)
  if unknown:
    raise ValueError(f'{where}: unknown field(s) {unknown}; expected a '
                     f'subset of {sorted(known)}')
  return cls(**values)


def _optional_type(hint: Any) -> type | None:
  """`X` of a field annotated `X | None` (or `Optional[X]`), else None."""
  args = [a for a in typing.get_args(hint) if a is not type(None)]
  if len(args) == 1 and len(typing.get_args(hint)) == 2:
    return args[0]
  return None


def config_dict_from(instance: Any, *, omit: tuple[str, ...] = ()
                     ) -> ml_collections.ConfigDict:
  """The fields of dataclass `instance`, in their order, as a `ConfigDict`.

  This is how an `ml_collections` config takes its defaults from the frozen
  dataclass that owns them, instead of typing the numbers again. A nested
  dataclass becomes a nested ConfigDict; a None field of type `X | None` a
  placeholder of `X`, so that `--config.<field>=` still parses an `X`. The
  inverse is `dataclass_from_mapping` (per section).

  Args:
    instance: a dataclass instance (e.g. `sim.config.PROTOCOL`).
    omit: fields to leave out (e.g. a section the command line does not
      expose).
  """
  if not dataclasses.is_dataclass(instance) or isinstance(instance, type):
    raise TypeError(f'config_dict_from: expected a dataclass instance, got '
                    f'{instance!r}')
  hints = typing.get_type_hints(type(instance))
  config = ml_collections.ConfigDict()
  for field in dataclasses.fields(instance):
    if field.name in omit:
      continue
    value = getattr(instance, field.name)
    if dataclasses.is_dataclass(value):
      value = config_dict_from(value)
    elif value is None:
      inner = _optional_type(hints[field.name])
      if inner is None:
        raise TypeError(f'config_dict_from: {type(instance).__name__}.'
                        f'{field.name} is None but not typed `X | None`')
      value = ml_collections.config_dict.placeholder(inner)
    config[field.name] = value
  return config
