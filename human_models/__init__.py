"""Human reaching motion: layouts, synthesis, recorded data, sensors, task priors, ergonomics.

Depends on numpy and scipy only (no PyBullet, no torch).
"""

from human_models.body import BodyModel, BodyMotion, skeleton_from_hand
from human_models.data import (
    ARM_ANGLE_NAMES,
    JOINT_NAMES,
    N_JOINTS,
    SPLIT_KINDS,
    ReachDataset,
    ReachTrajectory,
)
from human_models.ergonomics import (
    ALPHA_TI,
    mental_workload,
    physical_workload,
    tolerance_index,
)
from human_models.errors import RecordedDataError
from human_models.layouts import LAYOUT_NAMES, LAYOUTS, SCENES, Layout, SceneSpec, get_layout
from human_models.names import lazy_exports
from human_models.prior import TaskPrior, sequence_priors, synthetic_prior, task_sequences
from human_models.recorded import fit_layout, load_recorded
from human_models.sensors import (
    SENSOR_NAMES,
    SENSORS,
    SensorPreset,
    apply_sensor,
    get_sensor,
    resample,
)
from human_models.synthesis import (
    SubjectProfile,
    Variability,
    make_subjects,
    minimum_jerk,
    minimum_jerk_retarget,
    sample_reach,
    synthesize,
)

__all__ = [
    "ALPHA_TI",
    "ARM_ANGLE_NAMES",
    "JOINT_NAMES",
    "LAYOUTS",
    "LAYOUT_NAMES",
    "N_JOINTS",
    "SCENES",
    "SENSORS",
    "SENSOR_NAMES",
    "SPLIT_KINDS",
    "BodyModel",
    "BodyMotion",
    "Layout",
    "ReachDataset",
    "ReachTrajectory",
    "RecordedDataError",
    "SceneSpec",
    "SensorPreset",
    "SubjectProfile",
    "TaskPrior",
    "Variability",
    "apply_sensor",
    "fit_layout",
    "get_layout",
    "get_sensor",
    "load_recorded",
    "make_subjects",
    "mental_workload",
    "minimum_jerk",
    "minimum_jerk_retarget",
    "physical_workload",
    "resample",
    "sample_reach",
    "sequence_priors",
    "skeleton_from_hand",
    "synthesize",
    "synthetic_prior",
    "task_sequences",
    "tolerance_index",
]

__version__: str  # the distribution's (human_models.version), read on first use
__getattr__ = lazy_exports(__name__, {"__version__": "human_models.version"})
