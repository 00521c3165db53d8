"""cplanner_jax: ConsistencyPlanner in pure JAX/Flax.

Layers, each importing only its own and those before it (drawn in
`docs/development.md`, checked by `tests/test_structure.py`):
  data -> sim -> scenarios -> configs -> tokenize -> models, generative ->
  planning -> evaluation -> train, visualize; the command lines
  (`evaluate`, `demo`) on top. `configs` holds the defaults and the method
  registry (`configs/methods.py`); its suite defaults come from the
  scenario family registry.
"""

__version__ = '0.1.0'
