"""Benchmarks under test: benchmarks/ is not a package, so a test loads a
benchmark's module from its path."""

import importlib.util
import pathlib
import sys

BENCHMARKS = pathlib.Path(__file__).resolve().parents[1] / 'benchmarks'


def load_benchmark(name: str):
  """The module of `benchmarks/<name>.py`, registered as `name`."""
  spec = importlib.util.spec_from_file_location(name,
                                                BENCHMARKS / f'{name}.py')
  module = importlib.util.module_from_spec(spec)
  sys.modules[spec.name] = module
  spec.loader.exec_module(module)
  return module
