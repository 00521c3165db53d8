"""SDC scenario families: map template + SDC route/behaviour + key actors.

Each family builds a canonical-frame scene from a generator and a `mode`.
The mode is the expert's decision in a multimodal situation (yield or go,
lane change or keep, speed); everything drawn from the generator is drawn in
the same order whatever the mode, and the mode only acts from the current
frame on (`CURRENT_STEP`), so two modes of one seed share their history
exactly and differ only in the future.

Modules: `registry` (every family: name, id code, modes, builder, default
weight; `build`), `common` (what the builders share), and the builders by
group: `corridor` (cruise, lead brake, cut-in, pass stopped), `merges`
(merge, freeway merge), `u_turn`, `crosswalk`, `parked_street`, `junctions`
(unprotected left, right turn, stop sign).
"""

from cplanner_jax.scenarios.families.common import (CURRENT_STEP, NUM_STEPS,
                                                    WARMUP_STEPS, Scene)
from cplanner_jax.scenarios.families.registry import (BY_NAME, FAMILIES, MODES,
                                                      REGISTRY, Family, build,
                                                      check_weights,
                                                      default_weights)

__all__ = [
    'BY_NAME', 'CURRENT_STEP', 'FAMILIES', 'Family', 'MODES', 'NUM_STEPS',
    'REGISTRY', 'Scene', 'WARMUP_STEPS', 'build', 'check_weights',
    'default_weights',
]
