"""cplanner_jax: ConsistencyPlanner in pure JAX/Flax.

Layers, each importing only those before it:
  data -> sim -> scenarios -> tokenize -> generative -> models ->
  planning -> evaluation -> train, visualize; the command lines
  (`evaluate`, `demo`, ...) on top. `configs` (the defaults and the method
  registry, `configs/methods.py`) reads no layer above `sim`.
"""

__version__ = '0.1.0'
