"""Layouts nobody trained on: a scene's geometry drawn anew from a seed.

`draw_layout(name, rng)` returns a copy of scene `name` (`SCENES`) whose arrangement of targets,
starts and robot work places is turned about the person's place, stretched along and across the
person's facing direction, moved relative to the robot, raised or lowered with the table, and
whose targets are moved and resized one by one. The scene's structure stays: its targets'
number, names and order, its starts, task sequences and procedure and its rules, so every
predictor, rule and env of the scene runs on a drawn copy. A copy is named after its scene with
`DRAWN_SUFFIX` and names its scene in ``meta["drawn_from"]`` (`scene_rules` reads it): looking
a drawn copy up by name fails loudly instead of returning the scene's geometry.

A draw is kept only if the robot reaches every work place and no target comes closer to the
robot's base than the scene's own, and if its longest synthesized reach is no longer than the
scene's, so the scene's registered time limit holds (`human_models.reach_bounds.longest_reach_s`
bounds it by Fitts' law). Rejected draws are drawn again from the same generator, so a layout
is a deterministic function of the generator's state. The leaderboard draws one layout per task
seed from that seed's synthesis seed, which an official run hides (`leaderboard.trust.seal`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from human_models.layouts.spec import Layout

#: height (m) of the Panda's shoulder joint above its base (franka_panda URDF: link0 to joint 2)
PANDA_SHOULDER_M = 0.333
#: farthest (m) a work place may be from the Panda's shoulder: 0.855 m is the arm's reach
#: (Franka datasheet), less a margin for the gripper's pose
PANDA_REACH_M = 0.80
#: nearest (m) a target may come to the robot's base, horizontally, below which the base is
#: in the person's way
MIN_ROBOT_CLEARANCE_M = 0.30
#: ending of a drawn copy's name (``sort_bins`` -> ``sort_bins_drawn``)
DRAWN_SUFFIX = "_drawn"
#: draws tried before giving up (a scene's ranges keep most draws: see `tests/test_draw.py`)
MAX_DRAWS = 200


@dataclass(frozen=True)
class DrawRanges:
    """How far a drawn layout may depart from its scene (all our choices, sized so that a drawn
    scene stays a plausible table of the same task: PFT's bins 25-30 cm apart, Sec. V-A, stay
    19-33 cm apart).

    Attributes:
        turn_rad: the arrangement's heading about the person's place, uniform ±.
        stretch: range of the scale along and, independently, across the person's facing
            direction (uniform).
        shift_m: SD (m) of the person's and the arrangement's offset from the robot, per
            horizontal axis.
        table_dz_m: the table's height change (m), uniform ±.
        target_jitter_m: SD (m) of each target's own horizontal move.
        radius_scale: range of each target's radius scale (uniform).
    """

    turn_rad: float = 0.35
    stretch: tuple[float, float] = (0.8, 1.1)
    shift_m: float = 0.03
    table_dz_m: float = 0.05
    target_jitter_m: float = 0.015
    radius_scale: tuple[float, float] = (0.8, 1.2)

    def __post_init__(self) -> None:
        for name in ("turn_rad", "shift_m", "table_dz_m", "target_jitter_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"DrawRanges.{name} must be a finite number >= 0, got {value!r}")
        for name in ("stretch", "radius_scale"):
            lo, hi = getattr(self, name)
            if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
                raise ValueError(
                    f"DrawRanges.{name} must be (low, high) with 0 < low <= high, got "
                    f"{getattr(self, name)!r}"
                )


DEFAULT_RANGES = DrawRanges()


@dataclass(frozen=True)
class _Move:
    """One draw: the horizontal map about `pivot` (x -> pivot + A (x - pivot) + shift) and the
    height change."""

    pivot: np.ndarray
    matrix: np.ndarray
    shift: np.ndarray
    dz: float
    turn: float

    def points(self, p: np.ndarray) -> np.ndarray:
        """`p` (..., 3) moved: horizontally by the map, vertically by `dz`."""
        p = np.asarray(p, dtype=np.float64)
        out = p.copy()
        out[..., :2] = self.pivot + (p[..., :2] - self.pivot) @ self.matrix.T + self.shift
        out[..., 2] = p[..., 2] + self.dz
        return out


def _move(layout: Layout, ranges: DrawRanges, rng: np.random.Generator) -> _Move:
    """A random `_Move` about the person's mean place."""
    turn = float(rng.uniform(-ranges.turn_rad, ranges.turn_rad))
    along, across = rng.uniform(*ranges.stretch, size=2)
    c, s = math.cos(turn), math.sin(turn)
    matrix = np.array([[c, -s], [s, c]]) @ np.diag([along, across])
    shift = rng.normal(0.0, ranges.shift_m, size=2)
    dz = float(rng.uniform(-ranges.table_dz_m, ranges.table_dz_m))
    return _Move(layout.human_bases[:, :2].mean(axis=0), matrix, shift, dz, turn)


def _goals(layout: Layout, move: _Move) -> np.ndarray:
    """The robot's work poses moved with the arrangement, each turned by the arrangement's
    heading about the vertical."""
    pos = move.points(layout.robot_goals[:, :3])
    quat = (
        Rotation.from_euler("z", move.turn) * Rotation.from_quat(layout.robot_goals[:, 3:])
    ).as_quat()
    return np.hstack([pos, quat])


def _table(layout: Layout, move: _Move) -> tuple[np.ndarray, tuple[float, float]]:
    """A table top covering the scene's and the moved scene's, at the moved height."""
    (cx, cy, cz), (sx, sy) = layout.table_center, layout.table_size_m
    corners = np.array([[cx + a * sx / 2, cy + b * sy / 2, cz] for a in (-1, 1) for b in (-1, 1)])
    both = np.vstack([corners, move.points(corners)])
    lo, hi = both[:, :2].min(axis=0), both[:, :2].max(axis=0)
    centre = np.array([*(lo + hi) / 2, cz + move.dz])
    return centre, (float(hi[0] - lo[0]), float(hi[1] - lo[1]))


def _workspace(layout: Layout, move: _Move) -> tuple[np.ndarray, np.ndarray]:
    """The box around the moved corners of the scene's workspace."""
    lo, hi = layout.workspace_low, layout.workspace_high
    corners = np.array(
        [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    )
    moved = move.points(corners)
    return moved.min(axis=0), moved.max(axis=0)


def _candidate(layout: Layout, ranges: DrawRanges, rng: np.random.Generator) -> Layout:
    """One unchecked draw."""
    move = _move(layout, ranges, rng)
    k = layout.n_targets
    targets = move.points(layout.targets)
    targets[:, :2] += rng.normal(0.0, ranges.target_jitter_m, size=(k, 2))
    radius = layout.target_radius_m * rng.uniform(*ranges.radius_scale, size=k)
    centre, size = _table(layout, move)
    low, high = _workspace(layout, move)
    robot_base = layout.robot_base + np.array([0.0, 0.0, move.dz])
    return dataclasses.replace(
        layout,
        targets=targets,
        target_radius_m=radius,
        starts=move.points(layout.starts),
        human_bases=np.column_stack(
            [move.points(layout.human_bases)[:, :2], layout.human_bases[:, 2]]
        ),
        table_height_m=layout.table_height_m + move.dz,
        table_center=centre,
        table_size_m=size,
        robot_base=robot_base,
        robot_goals=_goals(layout, move),
        workspace_low=low,
        workspace_high=high,
        name=layout.name + DRAWN_SUFFIX,
        meta={**layout.meta, "drawn_from": layout.name},
    )


def robot_reach_m(layout: Layout) -> np.ndarray:
    """(K,) distance (m) of each robot work place from the Panda's shoulder."""
    shoulder = layout.robot_base + np.array([0.0, 0.0, PANDA_SHOULDER_M])
    return np.linalg.norm(layout.robot_goals[:, :3] - shoulder, axis=1)


def robot_clearance_m(layout: Layout) -> float:
    """Horizontal distance (m) from the robot's base to the nearest target."""
    return float(np.linalg.norm(layout.targets[:, :2] - layout.robot_base[:2], axis=1).min())


def fits(candidate: Layout, scene: Layout) -> bool:
    """Whether a drawn `candidate` of `scene` is kept (module docstring)."""
    clearance = min(MIN_ROBOT_CLEARANCE_M, robot_clearance_m(scene))
    reach = max(PANDA_REACH_M, float(robot_reach_m(scene).max()))
    reached = bool(robot_reach_m(candidate).max() <= reach)
    return reached and robot_clearance_m(candidate) >= clearance


def draw_layout(
    scene: str | Layout, rng: np.random.Generator, ranges: DrawRanges = DEFAULT_RANGES
) -> Layout:
    """A drawn copy of `scene` (module docstring); deterministic in `rng`'s state.

    Raises:
        ValueError: when `MAX_DRAWS` draws in a row are rejected (ranges too wide for the
            scene).
    """
    from human_models.layouts import get_layout

    base = get_layout(scene)
    for _ in range(MAX_DRAWS):
        candidate = _candidate(base, ranges, rng)
        if fits(candidate, base):
            return candidate
    raise ValueError(
        f"no drawn copy of layout {base.name!r} fits in {MAX_DRAWS} draws (the robot cannot "
        f"reach its work places or a reach outlasts the scene's time limit): narrow the ranges"
    )
