"""The paper's controller as pure array functions on ``(..., N, k)`` arrays.

- :mod:`.tracking`: feedback linearisation, eq (8)-(10) (spec section 3).
- :mod:`.formations`: formations as data (predecessor, distance, bearing), eq (19)/(20).
- :mod:`.paths`: leader and obstacle paths with exact derivatives.
- :mod:`.field`: the potential field of eq (21), corrected (erratum 21).
- :mod:`.switching`: formation switching (section 7) with hysteresis, dwell and blend.
"""

from __future__ import annotations

from carformation_env.control import field, formations, paths, switching, tracking
from carformation_env.control.field import FieldResult, field_acceleration, obstacle_signal
from carformation_env.control.formations import (
    FormationTable,
    chain_targets,
    formation_names,
    formation_table,
    register_formation,
    rigid_offsets,
    slot_positions,
    stack_tables,
)
from carformation_env.control.paths import PathSpec, path_eval
from carformation_env.control.switching import (
    SwitchState,
    blend_rate,
    blend_targets,
    reanchor,
    smooth_step,
    switch_update,
)
from carformation_env.control.tracking import linearizing_command, outer_loop, tracking_command

__all__ = [
    "field",
    "formations",
    "paths",
    "switching",
    "tracking",
    "FieldResult",
    "field_acceleration",
    "obstacle_signal",
    "FormationTable",
    "chain_targets",
    "formation_names",
    "formation_table",
    "register_formation",
    "rigid_offsets",
    "slot_positions",
    "stack_tables",
    "PathSpec",
    "path_eval",
    "SwitchState",
    "blend_rate",
    "blend_targets",
    "reanchor",
    "smooth_step",
    "switch_update",
    "linearizing_command",
    "outer_loop",
    "tracking_command",
]
