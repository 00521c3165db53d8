"""The embedded, procedurally generated scenario suite (WOMD format).

Layers: `polyline` (NumPy geometry) -> `lane_graph` + `maps` (package: road
networks with WOMD map semantics and typed anchors) -> `agents` + `traffic`
(the privileged traffic model) -> `families` (package: the SDC scenario
families, multimodal modes, and their one registry) -> `assemble` (padded
`Scenario`) -> `validate` (simulator metrics) -> `generate` (the command
`python -m cplanner_jax.scenarios.generate`: shards, manifest).
"""
