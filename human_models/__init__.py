"""Human reaching motion: layouts, synthesis, recorded data, sensors, task priors, ergonomics.

Depends on numpy and scipy only (no PyBullet, no torch).
"""

from human_models.data import (
    ARM_ANGLE_NAMES,
    JOINT_NAMES,
    N_JOINTS,
    SPLIT_KINDS,
    ReachDataset,
    ReachTrajectory,
)
from human_models.errors import RecordedDataError
from human_models.layouts import LAYOUT_NAMES, LAYOUTS, SCENES, Layout, SceneSpec, get_layout

__all__ = [
    "ARM_ANGLE_NAMES",
    "JOINT_NAMES",
    "LAYOUTS",
    "LAYOUT_NAMES",
    "N_JOINTS",
    "SCENES",
    "SPLIT_KINDS",
    "Layout",
    "ReachDataset",
    "ReachTrajectory",
    "RecordedDataError",
    "SceneSpec",
    "get_layout",
]
