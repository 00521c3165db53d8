"""cplanner_jax: ConsistencyPlanner in pure JAX/Flax.

Layers, each importing only its own and those before it (drawn in
`docs/development.md`, checked by `tests/test_structure.py`):
  data -> sim -> scenarios -> tokenize -> generative -> configs -> models ->
  planning -> evaluation -> train, visualize; the command lines
  (`evaluate`, `demo`) on top. `configs` holds the `ml_collections`
  defaults, built from the frozen dataclasses of the layers below it (each
  default has one owner, `docs/development.md`), and the method registry
  (`configs/methods.py`).
"""

__version__ = '0.1.0'
