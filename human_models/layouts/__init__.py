"""The six scenes: one table (`SCENES`) drives layouts, env ids, scene rules, docs and tests.

`spec` holds the table, the rules and the `Layout` data model; `scenes` builds each layout.
"""

from __future__ import annotations

from human_models.layouts.scenes import (
    assembly_layout,
    clear_goals,
    grid_2x2_layout,
    grid_3x3_layout,
    handover_layout,
    hint_grid_layout,
    sort_bins_layout,
)
from human_models.layouts.spec import (
    DOWN_QUAT,
    HANDOVER_RULES,
    KIND_RULES,
    SCENES,
    Layout,
    Posture,
    SceneKind,
    SceneRules,
    SceneSpec,
    scene_rules,
)
from human_models.names import lookup

_BUILDERS = {
    "sort_bins": sort_bins_layout,
    "grid_2x2": grid_2x2_layout,
    "grid_3x3": grid_3x3_layout,
    "hint_grid": hint_grid_layout,
    "handover": handover_layout,
    "assembly": assembly_layout,
}
if tuple(_BUILDERS) != tuple(s.layout for s in SCENES):
    raise RuntimeError("every row of SCENES needs its layout builder, in the table's order")

#: Every layout by name, built once (layouts are frozen).
LAYOUTS: dict[str, Layout] = {name: build() for name, build in _BUILDERS.items()}
LAYOUT_NAMES: tuple[str, ...] = tuple(LAYOUTS)


def get_layout(name: str | Layout) -> Layout:
    """The layout called `name` (a `Layout` is returned as is).

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    return lookup(LAYOUTS, name, Layout, "layout")


__all__ = [
    "DOWN_QUAT",
    "HANDOVER_RULES",
    "KIND_RULES",
    "LAYOUTS",
    "LAYOUT_NAMES",
    "SCENES",
    "Layout",
    "Posture",
    "SceneKind",
    "SceneRules",
    "SceneSpec",
    "clear_goals",
    "get_layout",
    "scene_rules",
]
