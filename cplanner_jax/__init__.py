"""cplanner_jax: ConsistencyPlanner in pure JAX/Flax.

Layers, each importing only its own and those before it (drawn in
`docs/development.md`, checked by `tests/test_structure.py`):
  the utilities and the method registry (`methods.py`) -> data -> sim ->
  scenarios -> tokenize -> generative -> models -> planning -> evaluation
  -> train, visualize -> configs; the command lines (`evaluate`, `demo`,
  `model_summary`) on top. `configs` holds the `ml_collections` defaults,
  built from the frozen dataclasses of the layers below it (each default
  has one owner, `docs/development.md`).
"""

__version__ = '0.1.0'
