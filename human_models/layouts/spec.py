"""The scene table (`SCENES`), each scene's rules (`SceneRules`) and the `Layout` data model.

World frame (every layout): metres, z up, floor at z = 0. The person stands or sits with the
midpoint of the shoulders above ``human_bases[s]`` and faces +x; the right hand is on the -y side.
The table top is at ``table_height_m``; the robot stands across or beside the table.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

Posture = Literal["standing", "seated"]
SceneKind = Literal["bins", "handover", "assembly"]

#: Gripper pointing straight down (quaternion x, y, z, w): a rotation of π about x.
DOWN_QUAT = (1.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SceneRules:
    """How a scene runs: the robot's working poses and the human's scene behaviour.

    Attributes:
        work_height_m: if set, the robot works at this height (m) above the table top instead
            of at its goal poses' height (for work places far enough, >= 0.5 m, from every
            target to work *in* the place: in ``sort_bins`` the robot then works inside a bin,
            so a wrong commit that sends it into the human's bin is a measured conflict).
        ready_back_m, ready_up_m: the robot's ready pose is `ready_back_m` (m) from the robot
            goals' centroid toward the robot base and `ready_up_m` above the highest goal.
        ready_goal_orientation: the ready pose takes the goals' orientation (else gripper down).
        closed_loop_handover: the hand re-targets to the gripper once the robot heads for the
            correct handover point (MEDIRL), and the reaching arm's contact with the robot is
            intended (not a conflict) while the commitment is correct.
        chained_starts: in a task sequence, each reach starts where the previous one ended
            (the task is continuous) and the hand acts at each target before moving on.
    """

    work_height_m: float | None = None
    ready_back_m: float = 0.25
    ready_up_m: float = 0.10
    ready_goal_orientation: bool = False
    closed_loop_handover: bool = False
    chained_starts: bool = False


#: Rules of the handover scene: the ready pose behind and above the handover points, with their
#: orientation, clear of the lifted hand paths; the loop closed.
HANDOVER_RULES = SceneRules(
    ready_back_m=0.22, ready_up_m=0.20, ready_goal_orientation=True, closed_loop_handover=True
)
#: Rules of a layout outside the scene table (e.g. fitted to recorded data), by its kind.
KIND_RULES: dict[str, SceneRules] = {
    "bins": SceneRules(),
    "handover": HANDOVER_RULES,
    "assembly": SceneRules(chained_starts=True),
}


@dataclass(frozen=True)
class SceneSpec:
    """One row of the scene table: layout name, Gymnasium id, source paper, notes, rules."""

    layout: str
    env_id: str
    source: str
    notes: str
    rules: SceneRules = field(default_factory=SceneRules)


#: The scene table (docs/ARCHITECTURE.md). Everything else derives from it.
SCENES: tuple[SceneSpec, ...] = (
    SceneSpec(
        "sort_bins",
        "ReachEnvs/SortBins-v0",
        "PFT, 1-axis task",
        "3 starts × 4 bins",
        SceneRules(work_height_m=0.10),
    ),
    SceneSpec("grid_2x2", "ReachEnvs/Grid2x2-v0", "PFT, 2-axes task", "arm-DOF features matter"),
    SceneSpec("grid_3x3", "ReachEnvs/Grid3x3-v0", "PFT, task-prior study", "task sequences"),
    SceneSpec("hint_grid", "ReachEnvs/HintGrid-v0", "HINT", "176 cells, free starts"),
    SceneSpec(
        "handover",
        "ReachEnvs/Handover-v0",
        "MEDIRL",
        "robot meets the hand",
        HANDOVER_RULES,
    ),
    SceneSpec(
        "assembly",
        "ReachEnvs/Assembly-v0",
        "FST-Trans",
        "13-joint assembly sequences",
        KIND_RULES["assembly"],
    ),
)


def _arr(a: Any) -> np.ndarray:
    out = np.array(a, dtype=np.float64, copy=True)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class Layout:
    """Geometry of one scene (metres, radians, world frame z-up).

    Attributes:
        name: layout name (a row of `SCENES`).
        kind: ``bins`` (robot works a complementary place), ``handover`` (robot meets the hand)
            or ``assembly`` (robot keeps clear of a multi-step task).
        targets: (K, 3) target centres on the table top.
        target_names: K names.
        target_radius_m: (K,) radius of each target's area; synthesized end points are jittered
            within it.
        starts: (S, 3) nominal hand start positions.
        start_radius_m: radius of the start jitter; ``free_start`` layouts draw starts anywhere in
            that radius and label them ``start=-1``.
        human_bases: (S, 3) floor point below the shoulder midpoint for each start.
        posture: ``standing`` or ``seated``.
        table_height_m: height of the table top.
        table_center: (3,) centre of the table top; ``table_size_m`` its (x, y) extent.
        robot_base: (3,) Panda base position; ``robot_yaw_rad`` its heading.
        robot_goals: (K, 7) per-target robot goal pose (x, y, z, qx, qy, qz, qw): the handover
            point for ``handover``; a complementary, conflict-free work place otherwise.
        workspace_low, workspace_high: (3,) bounds of the reaching workspace.
        rate_hz: default sensor rate; ``default_sensor`` the sensor preset of the source paper.
        lift_height_m: height of the lift arc over the table where the task carries an object
            (0 for plain reaches).
        sequences: whether reaches come in task sequences (reach, act, move on).
        procedure: for sequence layouts, the task procedure as a list of target indices.
        hand_side: ``right`` or ``left``.
    """

    name: str
    kind: SceneKind
    targets: np.ndarray
    target_names: tuple[str, ...]
    target_radius_m: np.ndarray
    starts: np.ndarray
    start_radius_m: float
    human_bases: np.ndarray
    posture: Posture
    table_height_m: float
    table_center: np.ndarray
    table_size_m: tuple[float, float]
    robot_base: np.ndarray
    robot_yaw_rad: float
    robot_goals: np.ndarray
    workspace_low: np.ndarray
    workspace_high: np.ndarray
    rate_hz: float
    default_sensor: str
    lift_height_m: float = 0.0
    free_start: bool = False
    sequences: bool = False
    procedure: tuple[int, ...] = ()
    hand_side: Literal["right", "left"] = "right"
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in (
            "targets",
            "target_radius_m",
            "starts",
            "human_bases",
            "table_center",
            "robot_base",
            "robot_goals",
            "workspace_low",
            "workspace_high",
        ):
            object.__setattr__(self, name, _arr(getattr(self, name)))
        k = self.targets.shape[0]
        if self.targets.shape != (k, 3) or k < 2:
            raise ValueError(f"targets must be (K>=2, 3), got {self.targets.shape}")
        if len(self.target_names) != k:
            raise ValueError(f"{len(self.target_names)} target names for {k} targets")
        if self.target_radius_m.shape != (k,):
            raise ValueError(f"target_radius_m must be ({k},), got {self.target_radius_m.shape}")
        if self.starts.ndim != 2 or self.starts.shape[1] != 3:
            raise ValueError(f"starts must be (S, 3), got {self.starts.shape}")
        if self.human_bases.shape != self.starts.shape:
            raise ValueError("human_bases must have one row per start")
        if self.robot_goals.shape != (k, 7):
            raise ValueError(f"robot_goals must be ({k}, 7), got {self.robot_goals.shape}")
        if self.posture not in ("standing", "seated"):
            raise ValueError(f"posture must be 'standing' or 'seated', got {self.posture!r}")
        if self.hand_side not in ("right", "left"):
            raise ValueError(f"hand_side must be 'right' or 'left', got {self.hand_side!r}")
        object.__setattr__(self, "target_names", tuple(self.target_names))
        object.__setattr__(self, "procedure", tuple(int(p) for p in self.procedure))
        object.__setattr__(self, "table_size_m", tuple(float(v) for v in self.table_size_m))

    @property
    def n_targets(self) -> int:
        """K, the number of targets."""
        return int(self.targets.shape[0])

    @property
    def n_starts(self) -> int:
        """S, the number of nominal start positions."""
        return int(self.starts.shape[0])

    @property
    def n_motion_classes(self) -> int:
        """PFT's motion classes: start × target (K for free-start layouts)."""
        return self.n_targets * (1 if self.free_start else self.n_starts)

    @property
    def env_id(self) -> str | None:
        """The Gymnasium id of this layout's scene (None for a layout fitted to recorded data or
        drawn from a scene, `human_models.layouts.draw`: neither is the registered scene)."""
        return next((s.env_id for s in SCENES if s.layout == self.name), None)

    def to_dict(self) -> dict[str, Any]:
        """JSON-serializable form; `from_dict` inverts it exactly."""
        out: dict[str, Any] = {}
        for name in self.__dataclass_fields__:
            v = getattr(self, name)
            out[name] = v.tolist() if isinstance(v, np.ndarray) else v
        out["target_names"] = list(self.target_names)
        out["procedure"] = list(self.procedure)
        out["table_size_m"] = list(self.table_size_m)
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Layout:
        """Inverse of `to_dict`; unknown keys raise `ValueError`."""
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown layout fields {sorted(unknown)}")
        return cls(**d)

    def equals(self, other: Layout) -> bool:
        """Exact equality of every field."""
        return self.to_dict() == other.to_dict()

    def __repr__(self) -> str:
        return (
            f"Layout({self.name!r}, kind={self.kind!r}, targets={self.targets.shape}, "
            f"starts={self.starts.shape}, rate_hz={self.rate_hz:g})"
        )


def scene_rules(layout: Layout) -> SceneRules:
    """The rules of `layout`'s row in `SCENES` (for a drawn copy, its scene's:
    ``meta["drawn_from"]``), or those of its kind (`KIND_RULES`)."""
    scene = layout.meta.get("drawn_from", layout.name)
    spec = next((s for s in SCENES if s.layout == scene), None)
    return spec.rules if spec is not None else KIND_RULES[layout.kind]
