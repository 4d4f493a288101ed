"""The six scene layouts, built from their source papers' geometry (`human_models.layouts`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from human_models.layouts.spec import DOWN_QUAT, Layout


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


#: Table top height (m) of the standing scenes (standing work height, PFT Sec. V-A).
STANDING_TABLE_M = 0.95


def _across_table(
    table_x: float, size_m: tuple[float, float], robot_x: float, table_z: float = STANDING_TABLE_M
) -> dict[str, Any]:
    """`Layout` fields of a table of (x, y) extent `size_m` centred at (`table_x`, 0) and of the
    robot's base across it at (`robot_x`, 0), both at the table top `table_z` (m)."""
    return {
        "table_center": [table_x, 0.0, table_z],
        "table_size_m": size_m,
        "robot_base": [robot_x, 0.0, table_z],
    }


def _standing_scene(**fields: Any) -> Layout:
    """A `Layout` of a standing scene: table top at `STANDING_TABLE_M`, the person's base 5 cm
    behind the origin, the robot across the table facing -x; `fields` set the rest (and may
    override these)."""
    defaults = {
        "kind": "bins",
        "posture": "standing",
        "table_height_m": STANDING_TABLE_M,
        "human_bases": [[-0.05, 0.0, 0.0]],
        "robot_yaw_rad": np.pi,
    }
    return Layout(**{**defaults, **fields})


def sort_bins_layout() -> Layout:
    """PFT's 1-axis task: four bins on a line, three starts."""
    # PFT (Pérez-D'Arpino & Shah 2015, Sec. V-A): four targets on a line, 25–30 cm apart; the
    # subject stands 30 cm from the bin axis; three initial hand positions on a parallel axis
    # 35 cm from the objects (our reading of "separated from the objects by 35 cm along a parallel
    # axis") -> 3 × 4 = 12 motion classes. Standing work height 0.95 m.
    table_z = STANDING_TABLE_M
    bins_y = np.array([-0.39, -0.13, 0.13, 0.39])  # 26 cm apart
    targets = np.column_stack([np.full(4, 0.42), bins_y, np.full(4, table_z + 0.04)])
    start_y = np.array([-0.22, 0.0, 0.22])
    starts = np.column_stack([np.full(3, 0.42 - 0.35), start_y, np.full(3, table_z + 0.04)])
    bases = np.tile([-0.12, 0.02, 0.0], (3, 1))  # the chest 30 cm from the bin axis
    return _standing_scene(
        name="sort_bins",
        targets=targets,
        target_names=("bin_1", "bin_2", "bin_3", "bin_4"),
        target_radius_m=np.full(4, 0.04),
        starts=starts,
        start_radius_m=0.015,
        human_bases=bases,
        **_across_table(0.50, (0.90, 1.40), 1.02),
        robot_goals=clear_goals(targets, starts, targets, 0.25),
        workspace_low=[0.0, -0.60, table_z],
        workspace_high=[0.65, 0.60, table_z + 0.45],
        rate_hz=120.0,  # Vicon at 120 Hz (PFT, Sec. V)
        default_sensor="vicon120",
        lift_height_m=0.0,
    )


def _pft_grid(
    name: str,
    xs: np.ndarray,
    ys: np.ndarray,
    names: tuple[str, ...],
    radius_m: float,
    half_width_m: float,
    **extra: Any,
) -> Layout:
    """A PFT grid scene: targets at the (x, y) grid points 4 cm above a standing-height table,
    one start, the robot across the table working beside the grid (`extra`: more `Layout`
    fields)."""
    table_z = STANDING_TABLE_M
    targets = np.array([[x, y, table_z + 0.04] for x in xs for y in ys])
    starts = np.array([[0.12, -0.18, table_z + 0.04]])
    return _standing_scene(
        name=name,
        targets=targets,
        target_names=names,
        target_radius_m=np.full(len(targets), radius_m),
        starts=starts,
        start_radius_m=0.03,
        **_across_table(0.60, (1.00, 1.20), 1.25),
        robot_goals=clear_goals(
            targets,
            starts,
            np.vstack([targets, _robot_side_places(targets, 0.2, (-0.3, 0.0, 0.3))]),
            0.25,
        ),
        workspace_low=[0.05, -half_width_m, table_z],
        workspace_high=[0.85, half_width_m, table_z + 0.45],
        rate_hz=120.0,
        default_sensor="vicon120",
        **extra,
    )


def grid_2x2_layout() -> Layout:
    """PFT's 2-axes task: four targets on a 30 × 40 cm grid."""
    # PFT Sec. V-B: four targets on a 30 × 40 cm grid; the subject 30 cm from the first row.
    xs, ys = np.array([0.42, 0.72]), np.array([-0.20, 0.20])
    names = ("near_right", "near_left", "far_right", "far_left")
    return _pft_grid("grid_2x2", xs, ys, names, radius_m=0.04, half_width_m=0.45)


def grid_3x3_layout() -> Layout:
    """PFT's task-prior study: nine overlapping targets visited in task sequences."""
    # PFT Sec. V-C: "a two-axes case with nine possible motion classes that frequently overlapped";
    # targets 15 cm apart so neighbouring reaches overlap. Reaches come in task sequences
    # (reach, act, return home); the next target follows the task procedure (TaskPrior).
    xs, ys = np.array([0.38, 0.53, 0.68]), np.array([-0.15, 0.0, 0.15])
    names = tuple(f"cell_{r}{c}" for r in range(3) for c in range(3))
    return _pft_grid(
        "grid_3x3",
        xs,
        ys,
        names,
        radius_m=0.03,
        half_width_m=0.40,
        sequences=True,
        # a fixed picking procedure through the grid (the task-level model follows it)
        procedure=(0, 4, 8, 2, 6, 1, 7, 3, 5),
    )


def hint_grid_layout() -> Layout:
    """HINT's 16 × 11 grid of 5 cm cells, free starts."""
    # HINT (Sec. 3): a 16 × 11 grid of 5 × 5 cm cells fixed on the table = 176 targets; the subject
    # starts wherever comfortable and moves freely (free starts), standing at the table; depth
    # camera + LED at the hand.
    table_z = STANDING_TABLE_M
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
    return _standing_scene(
        name="hint_grid",
        targets=targets,
        target_names=names,
        target_radius_m=np.full(rows * cols, 0.02),
        starts=starts,
        start_radius_m=0.10,
        **_across_table(0.55, (0.90, 1.10), 1.12),
        robot_goals=goals,
        workspace_low=[0.05, -0.45, table_z],
        workspace_high=[0.85, 0.45, table_z + 0.40],
        rate_hz=30.0,
        default_sensor="depthcam30",
        free_start=True,
    )


def handover_layout() -> Layout:
    """MEDIRL's four bowls and the robot meeting the hand at a handover point."""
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
        starts=np.array([start]),
        start_radius_m=0.03,
        human_bases=np.zeros((1, 3)),
        posture="seated",
        table_height_m=table_z,
        **_across_table(0.75, (0.90, 0.90), 1.32, table_z),
        robot_yaw_rad=np.pi,
        robot_goals=goals,
        workspace_low=np.array([0.40, -0.30, table_z]),  # the 60 × 60 cm workspace
        workspace_high=np.array([1.00, 0.30, table_z + 0.40]),
        rate_hz=30.0,  # MEDIRL recorded at 30 Hz
        default_sensor="mediapipe30",
        lift_height_m=0.06,  # the block is carried over the table
    )


def assembly_layout() -> Layout:
    """FST-Trans's assembly: parts and tools around a fixture, continuous sequences."""
    # FST-Trans (Sec. 4.1): (1) take and install an interface; (2) take the wrench, tighten, put it
    # back; (3) take a bolt and install it; (4) take a nut and install it; (5) take the
    # screwdriver, screw, put it back. Parts and tools at fixed places around a fixture.
    table_z = STANDING_TABLE_M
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
    return _standing_scene(
        name="assembly",
        kind="assembly",
        targets=targets,
        target_names=("fixture", "interface", "wrench", "bolt", "nut", "screwdriver"),
        target_radius_m=np.full(6, 0.03),
        starts=[start],
        start_radius_m=0.03,
        **_across_table(0.60, (0.90, 1.20), 1.15),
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
