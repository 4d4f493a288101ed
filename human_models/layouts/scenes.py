"""The six scenes: one table (`SCENES`) drives layouts, env ids, docs and tests.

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
class SceneSpec:
    """One row of the scene table."""

    layout: str
    env_id: str
    source: str
    notes: str


#: The scene table (DESIGN.md). Everything else derives from it.
SCENES: tuple[SceneSpec, ...] = (
    SceneSpec("sort_bins", "ReachEnvs/SortBins-v0", "PFT, 1-axis task", "3 starts × 4 bins"),
    SceneSpec("grid_2x2", "ReachEnvs/Grid2x2-v0", "PFT, 2-axes task", "arm-DOF features matter"),
    SceneSpec("grid_3x3", "ReachEnvs/Grid3x3-v0", "PFT, task-prior study", "task sequences"),
    SceneSpec("hint_grid", "ReachEnvs/HintGrid-v0", "HINT", "176 cells, free starts"),
    SceneSpec("handover", "ReachEnvs/Handover-v0", "MEDIRL", "robot meets the hand"),
    SceneSpec("assembly", "ReachEnvs/Assembly-v0", "FST-Trans", "13-joint assembly sequences"),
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
        """The Gymnasium id of this layout's scene (None for a layout fitted to recorded data)."""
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


def _goal(pos: Any) -> list[float]:
    return [*map(float, pos), *DOWN_QUAT]


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Horizontal distance from points p (..., 2) to the segment a–b (2,)."""
    ab = b - a
    u = np.clip(((p - a) @ ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[..., None] * ab), axis=-1)


def clear_goals(
    targets: np.ndarray, starts: np.ndarray, places: np.ndarray, lift_m: float
) -> np.ndarray:
    """For each target, the work place (x, y, z + `lift_m`, gripper down) that keeps farthest from
    the person's hand path to that target: the place maximizing the smallest horizontal distance
    to the segments from every start to the target (ties: farther from the target)."""
    targets, starts, places = (np.asarray(a, dtype=np.float64) for a in (targets, starts, places))
    goals = []
    for t in targets:
        clear = np.min([_segment_distance(places[:, :2], s[:2], t[:2]) for s in starts], axis=0)
        far = np.linalg.norm(places[:, :2] - t[:2], axis=1)
        best = int(np.lexsort((-far, -np.round(clear, 3)))[0])
        goals.append(_goal(places[best] + np.array([0.0, 0.0, lift_m])))
    return np.array(goals)


def _robot_side_places(targets: np.ndarray, dx: float, ys: tuple[float, ...]) -> np.ndarray:
    """Work places on the robot's side of the targets, `dx` beyond the farthest row."""
    x = float(targets[:, 0].max()) + dx
    z = float(targets[:, 2].min())
    return np.array([[x, y, z] for y in ys])


def _sort_bins() -> Layout:
    # PFT (Pérez-D'Arpino & Shah 2015, Sec. V-A): four targets on a line, 25–30 cm apart; the
    # subject stands 30 cm from the bin axis; three initial hand positions on a parallel axis
    # 35 cm from the objects (our reading of "separated from the objects by 35 cm along a parallel
    # axis") -> 3 × 4 = 12 motion classes. Standing work height 0.95 m.
    table_z = 0.95
    bins_y = np.array([-0.39, -0.13, 0.13, 0.39])  # 26 cm apart
    targets = np.column_stack([np.full(4, 0.42), bins_y, np.full(4, table_z + 0.04)])
    start_y = np.array([-0.22, 0.0, 0.22])
    starts = np.column_stack([np.full(3, 0.42 - 0.35), start_y, np.full(3, table_z + 0.04)])
    bases = np.tile([-0.12, 0.02, 0.0], (3, 1))  # the chest 30 cm from the bin axis
    robot_base = np.array([1.02, 0.0, table_z])
    return Layout(
        name="sort_bins",
        kind="bins",
        targets=targets,
        target_names=("bin_1", "bin_2", "bin_3", "bin_4"),
        target_radius_m=np.full(4, 0.04),
        starts=starts,
        start_radius_m=0.015,
        human_bases=bases,
        posture="standing",
        table_height_m=table_z,
        table_center=[0.50, 0.0, table_z],
        table_size_m=(0.90, 1.40),
        robot_base=robot_base,
        robot_yaw_rad=np.pi,
        robot_goals=clear_goals(targets, starts, targets, 0.25),
        workspace_low=[0.0, -0.60, table_z],
        workspace_high=[0.65, 0.60, table_z + 0.45],
        rate_hz=120.0,  # Vicon at 120 Hz (PFT, Sec. V)
        default_sensor="vicon120",
        lift_height_m=0.0,
    )


def _grid_2x2() -> Layout:
    # PFT Sec. V-B: four targets on a 30 × 40 cm grid; the subject 30 cm from the first row.
    table_z = 0.95
    xs, ys = np.array([0.42, 0.72]), np.array([-0.20, 0.20])
    targets = np.array([[x, y, table_z + 0.04] for x in xs for y in ys])
    starts = np.array([[0.12, -0.18, table_z + 0.04]])
    return Layout(
        name="grid_2x2",
        kind="bins",
        targets=targets,
        target_names=("near_right", "near_left", "far_right", "far_left"),
        target_radius_m=np.full(4, 0.04),
        starts=starts,
        start_radius_m=0.03,
        human_bases=[[-0.05, 0.0, 0.0]],
        posture="standing",
        table_height_m=table_z,
        table_center=[0.60, 0.0, table_z],
        table_size_m=(1.00, 1.20),
        robot_base=[1.25, 0.0, table_z],
        robot_yaw_rad=np.pi,
        robot_goals=clear_goals(
            targets,
            starts,
            np.vstack([targets, _robot_side_places(targets, 0.2, (-0.3, 0.0, 0.3))]),
            0.25,
        ),
        workspace_low=[0.05, -0.45, table_z],
        workspace_high=[0.85, 0.45, table_z + 0.45],
        rate_hz=120.0,
        default_sensor="vicon120",
    )


def _grid_3x3() -> Layout:
    # PFT Sec. V-C: "a two-axes case with nine possible motion classes that frequently overlapped";
    # targets 15 cm apart so neighbouring reaches overlap. Reaches come in task sequences
    # (reach, act, return home); the next target follows the task procedure (TaskPrior).
    table_z = 0.95
    xs, ys = np.array([0.38, 0.53, 0.68]), np.array([-0.15, 0.0, 0.15])
    targets = np.array([[x, y, table_z + 0.04] for x in xs for y in ys])
    names = tuple(f"cell_{r}{c}" for r in range(3) for c in range(3))
    starts = np.array([[0.12, -0.18, table_z + 0.04]])
    return Layout(
        name="grid_3x3",
        kind="bins",
        targets=targets,
        target_names=names,
        target_radius_m=np.full(9, 0.03),
        starts=starts,
        start_radius_m=0.03,
        human_bases=[[-0.05, 0.0, 0.0]],
        posture="standing",
        table_height_m=table_z,
        table_center=[0.60, 0.0, table_z],
        table_size_m=(1.00, 1.20),
        robot_base=[1.25, 0.0, table_z],
        robot_yaw_rad=np.pi,
        robot_goals=clear_goals(
            targets,
            starts,
            np.vstack([targets, _robot_side_places(targets, 0.2, (-0.3, 0.0, 0.3))]),
            0.25,
        ),
        workspace_low=[0.05, -0.40, table_z],
        workspace_high=[0.85, 0.40, table_z + 0.45],
        rate_hz=120.0,
        default_sensor="vicon120",
        sequences=True,
        # a fixed picking procedure through the grid (the task-level model follows it)
        procedure=(0, 4, 8, 2, 6, 1, 7, 3, 5),
    )


def _hint_grid() -> Layout:
    # HINT (Sec. 3): a 16 × 11 grid of 5 × 5 cm cells fixed on the table = 176 targets; the subject
    # starts wherever comfortable and moves freely (free starts), standing at the table; depth
    # camera + LED at the hand.
    table_z = 0.95
    cols, rows = 16, 11
    ys = (np.arange(cols) - (cols - 1) / 2) * 0.05  # 80 cm wide
    xs = 0.25 + np.arange(rows) * 0.05  # 55 cm deep, first row 25 cm ahead
    targets = np.array([[x, y, table_z + 0.03] for x in xs for y in ys])
    names = tuple(f"cell_r{r:02d}_c{c:02d}" for r in range(rows) for c in range(cols))
    starts = np.array([[0.10, -0.16, table_z + 0.04]])
    # the robot works beside or beyond the grid, clear of the path to the target
    places = np.vstack(
        [
            [[0.55, 0.45, table_z + 0.03], [0.55, -0.45, table_z + 0.03]],
            _robot_side_places(targets, 0.17, (-0.3, 0.0, 0.3)),
        ]
    )
    goals = clear_goals(targets, starts, places, 0.25)
    return Layout(
        name="hint_grid",
        kind="bins",
        targets=targets,
        target_names=names,
        target_radius_m=np.full(rows * cols, 0.02),
        starts=starts,
        start_radius_m=0.10,
        human_bases=[[-0.05, 0.0, 0.0]],
        posture="standing",
        table_height_m=table_z,
        table_center=[0.55, 0.0, table_z],
        table_size_m=(0.90, 1.10),
        robot_base=[1.12, 0.0, table_z],
        robot_yaw_rad=np.pi,
        robot_goals=goals,
        workspace_low=[0.05, -0.45, table_z],
        workspace_high=[0.85, 0.45, table_z + 0.40],
        rate_hz=30.0,
        default_sensor="depthcam30",
        free_start=True,
    )


def _handover() -> Layout:
    # MEDIRL (Mitra et al., Sec. IV-A): four bowls of 14 cm diameter, {black, red} at 95 cm and
    # {yellow, green} at 115 cm from the user, symmetric and close together; a 60 × 60 cm
    # workspace on a 70 cm table; the user sits on a 45.7 cm chair 40 cm from its nearest edge.
    # Our reading: distances from the back of the chair (x = -0.25 m), which puts every bowl inside
    # the 60 × 60 cm workspace; the far pair needs a trunk lean, hence the handover.
    table_z = 0.70
    # near pair wide, far pair close to the midline, so that no bowl hides behind another
    # as seen from the start (each direction at least ~10° from the others)
    back_x, dy_near, dy_far = -0.25, 0.22, 0.08
    near_x = back_x + np.sqrt(0.95**2 - dy_near**2)
    far_x = back_x + np.sqrt(1.15**2 - dy_far**2)
    targets = np.array(
        [
            [far_x, dy_far, table_z + 0.04],  # yellow
            [near_x, dy_near, table_z + 0.04],  # black
            [near_x, -dy_near, table_z + 0.04],  # red
            [far_x, -dy_far, table_z + 0.04],  # green
        ]
    )
    # the hand starts beside the body, where the blocks are picked up (MEDIRL: a bowl 50 cm from
    # the dominant hand), and enters the workspace as it reaches forward
    start = np.array([0.28, -0.22, table_z + 0.06])
    # handover point: where the robot meets the hand, 55 % of the way from the start to the bowl
    # (users were comfortable reaching up to 60 % of the distance, MEDIRL Sec. V), 12 cm up.
    meet = start + 0.55 * (targets - start)
    meet[:, 2] = table_z + 0.12
    # gripper approaching the person, tilted 45° down (rotation of -135° about y: the tool z axis
    # points to -x and down), a pose the Panda reaches at that height
    q = (0.0, -np.sin(3 * np.pi / 8), 0.0, np.cos(3 * np.pi / 8))
    goals = np.array([[*p, *q] for p in meet])
    return Layout(
        name="handover",
        kind="handover",
        targets=targets,
        target_names=("yellow", "black", "red", "green"),
        target_radius_m=np.full(4, 0.07),  # 14 cm bowls
        starts=[start],
        start_radius_m=0.03,
        human_bases=[[0.0, 0.0, 0.0]],
        posture="seated",
        table_height_m=table_z,
        table_center=[0.75, 0.0, table_z],
        table_size_m=(0.90, 0.90),
        robot_base=[1.32, 0.0, table_z],
        robot_yaw_rad=np.pi,
        robot_goals=goals,
        workspace_low=[0.40, -0.30, table_z],  # the 60 × 60 cm workspace
        workspace_high=[1.00, 0.30, table_z + 0.40],
        rate_hz=30.0,  # MEDIRL recorded at 30 Hz
        default_sensor="mediapipe30",
        lift_height_m=0.06,  # the block is carried over the table
    )


def _assembly() -> Layout:
    # FST-Trans (Sec. 4.1): (1) take and install an interface; (2) take the wrench, tighten, put it
    # back; (3) take a bolt and install it; (4) take a nut and install it; (5) take the
    # screwdriver, screw, put it back. Parts and tools at fixed places around a fixture.
    table_z = 0.95
    targets = np.array(
        [
            [0.40, -0.02, table_z + 0.05],  # fixture (the work place)
            [0.30, -0.38, table_z + 0.04],  # interface
            [0.52, -0.32, table_z + 0.04],  # wrench
            [0.58, -0.05, table_z + 0.04],  # bolts
            [0.55, 0.22, table_z + 0.04],  # nuts
            [0.32, 0.30, table_z + 0.04],  # screwdriver
        ]
    )
    f, i, w, b, n, s = range(6)
    procedure = (i, f, w, f, w, b, f, n, f, s, f, s)
    start = np.array([0.20, -0.20, table_z + 0.05])
    # reaches run between any two places: keep clear of every such path
    goals = clear_goals(
        targets,
        np.vstack([targets, start]),
        _robot_side_places(targets, 0.22, (-0.35, 0.0, 0.35)),
        0.25,
    )
    return Layout(
        name="assembly",
        kind="assembly",
        targets=targets,
        target_names=("fixture", "interface", "wrench", "bolt", "nut", "screwdriver"),
        target_radius_m=np.full(6, 0.03),
        starts=[start],
        start_radius_m=0.03,
        human_bases=[[-0.05, 0.0, 0.0]],
        posture="standing",
        table_height_m=table_z,
        table_center=[0.60, 0.0, table_z],
        table_size_m=(0.90, 1.20),
        robot_base=[1.15, 0.0, table_z],
        robot_yaw_rad=np.pi,
        robot_goals=goals,
        workspace_low=[0.05, -0.50, table_z],
        workspace_high=[0.80, 0.50, table_z + 0.45],
        rate_hz=30.0,  # Azure Kinect at 30 FPS (FST-Trans Sec. 4.1)
        default_sensor="kinect30",
        lift_height_m=0.08,
        free_start=True,
        sequences=True,
        procedure=procedure,
    )


_BUILDERS = {
    "sort_bins": _sort_bins,
    "grid_2x2": _grid_2x2,
    "grid_3x3": _grid_3x3,
    "hint_grid": _hint_grid,
    "handover": _handover,
    "assembly": _assembly,
}
assert tuple(_BUILDERS) == tuple(s.layout for s in SCENES)

#: Every layout by name, built once (layouts are frozen).
LAYOUTS: dict[str, Layout] = {name: build() for name, build in _BUILDERS.items()}
LAYOUT_NAMES: tuple[str, ...] = tuple(LAYOUTS)


def get_layout(name: str | Layout) -> Layout:
    """The layout called `name` (a `Layout` is returned as is).

    Raises:
        ValueError: for an unknown name, listing the known ones.
    """
    if isinstance(name, Layout):
        return name
    try:
        return LAYOUTS[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown layout {name!r}; expected one of {LAYOUT_NAMES}") from None
