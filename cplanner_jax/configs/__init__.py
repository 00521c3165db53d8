"""The project's `ml_collections` defaults, one `get_config()` per module.

They live inside the package so that an installed (non-editable) package has
them: `evaluate` (the closed-loop evaluator), `suite` (the generated scenario
suite) and `tokenizer` (the scene tokenizer). The repository's `configs/*.py`
re-export them for `--config configs/<name>.py` command lines;
`cplanner_jax.config_files.load('<name>')` returns one by name. Beside
them, `methods` is the registry of method names (no `get_config()`): every
policy the evaluator drives and the planner kind each learned one loads.
"""
