"""`fit_layout`: a ``bins`` layout built around recorded reaches (metres, world frame z-up)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from human_models.data import JOINT_NAMES, ReachTrajectory
from human_models.layouts import Layout, clear_goals

#: Fitted-layout geometry (metres), our choices: the table top sits this far below the lowest
#: target, the workspace box extends this far beyond the data, the robot base this far beyond the
#: targets.
_TABLE_BELOW_TARGETS_M = 0.02
_WORKSPACE_MARGIN_M = 0.05
_ROBOT_BEYOND_M = 0.40
_BASE_BEHIND_M, _BASE_SIDE_M = 0.23, 0.17  # shoulder midpoint vs hand start, as in sort_bins
_GOAL_LIFT_M = 0.25  # same lift as the built-in bins layouts
_SHOULDER_L, _SHOULDER_R = JOINT_NAMES.index("shoulder_l"), JOINT_NAMES.index("shoulder_r")


def fit_layout(
    trajectories: Sequence[ReachTrajectory],
    *,
    name: str = "recorded",
    base: Layout | None = None,
    hand_side: Literal["right", "left"] = "right",
) -> Layout:
    """A ``bins`` layout fitted to recorded reaches (metres, world frame z-up).

    - targets: mean last finite hand point of the reaches of each target label (0..K-1, every
      label needs a reach); names from ``meta['target_name']`` when consistent, else
      ``target_<k>``; radius: twice the RMS spread of the end points, clipped to [2, 10] cm and to
      half the distance to the nearest other target.
    - starts: mean first finite hand point per start label; without start labels (all -1) one
      start at the mean first point, ``free_start=True``, radius the RMS spread (>= 3 cm).
    - table top 2 cm below the lowest target; the person stands (table >= 0.8 m) or sits behind
      the starts, away from the targets and towards the body's middle (or under the shoulder
      midpoint at the first frame when joints are given);
      the robot base 40 cm beyond the farthest target, facing the person; robot goals the
      farthest-target work place 25 cm up (as `human_models.layouts` does for bins); workspace the
      data's bounding box plus 5 cm; rate the median of the reaches' rates.

    With `base`, its targets and starts are replaced where the data has reaches (the rest are kept)
    and its other fields (kind, names, posture, table, robot base...) are kept; the workspace grows
    to hold the data; robot goals are recomputed for kind ``bins``.

    Raises:
        ValueError: no usable reach, fewer than 2 targets, or a target label without reaches.
    """
    trajs = list(trajectories)
    ends = _EndPoints.of(trajs)
    k = _n_targets(ends.labels, base)
    targets, radius = _fit_targets(ends, k, base)
    starts = _fit_starts(trajs, ends, base)
    rates = [tr.rate_hz for tr in trajs if tr.rate_hz > 0]
    rate = float(np.median(rates)) if rates else (base.rate_hz if base is not None else 30.0)
    hands = np.concatenate([tr.hand for tr in trajs])
    hands = hands[np.all(np.isfinite(hands), axis=1)]
    allp = np.concatenate([hands, targets, starts.points])
    low = allp.min(axis=0) - _WORKSPACE_MARGIN_M
    high = allp.max(axis=0) + _WORKSPACE_MARGIN_M
    goals = clear_goals(targets, starts.points, targets, _GOAL_LIFT_M)
    meta = {"source": "fit_layout", "n_reaches": len(trajs)}
    if base is None:
        return Layout(
            name=name,
            kind="bins",
            targets=targets,
            target_names=tuple(_target_names(trajs, ends.used, k)),
            target_radius_m=radius,
            starts=starts.points,
            start_radius_m=float(starts.radius),
            robot_goals=goals,
            workspace_low=low,
            workspace_high=high,
            rate_hz=rate,
            default_sensor="none",
            free_start=starts.free,
            hand_side=hand_side,
            meta=meta,
            **_scene(trajs, ends.used, targets, starts, hand_side),
        )
    return dataclasses.replace(
        base,
        name=name,
        targets=targets,
        target_radius_m=radius,
        starts=starts.points if len(starts.points) == base.n_starts else base.starts,
        workspace_low=np.minimum(base.workspace_low, low),
        workspace_high=np.maximum(base.workspace_high, high),
        robot_goals=goals if base.kind == "bins" else base.robot_goals,
        rate_hz=rate,
        meta={**base.meta, **meta, "base": base.name},
    )


def _scene(
    trajs: list[ReachTrajectory],
    used: list[int],
    targets: np.ndarray,
    starts: _Starts,
    hand_side: str,
) -> dict[str, Any]:
    """Where the person, the table and the robot go (`Layout` fields): the person behind the
    starts, the robot beyond the targets facing them, the table under both."""
    centre = targets[:, :2].mean(axis=0)
    toward = centre - starts.points[:, :2].mean(axis=0)
    norm = float(np.linalg.norm(toward))
    u = toward / norm if norm > 1e-9 else np.array([1.0, 0.0])  # from the person to the targets
    table_z = float(targets[:, 2].min() - _TABLE_BELOW_TARGETS_M)
    proj = float(((targets[:, :2] - centre) @ u).max())
    robot_xy = centre + (proj + _ROBOT_BEYOND_M) * u
    lo_xy = np.minimum(targets[:, :2].min(axis=0), starts.points[:, :2].min(axis=0))
    hi_xy = np.maximum(targets[:, :2].max(axis=0), starts.points[:, :2].max(axis=0))
    return {
        "human_bases": _human_bases(trajs, used, starts, u, hand_side),
        "posture": "standing" if table_z >= 0.8 else "seated",
        "table_height_m": table_z,
        "table_center": [*(0.5 * (lo_xy + hi_xy)), table_z],
        "table_size_m": tuple(float(v) for v in np.maximum(hi_xy - lo_xy + 0.30, 0.50)),
        "robot_base": [*robot_xy, table_z],
        "robot_yaw_rad": float(math.atan2(-u[1], -u[0])),
    }


@dataclass(frozen=True)
class _EndPoints:
    """The reaches with a finite hand frame: their indices, target labels, first and last points."""

    used: list[int]
    labels: np.ndarray
    firsts: np.ndarray
    ends: np.ndarray

    @classmethod
    def of(cls, trajs: list[ReachTrajectory]) -> _EndPoints:
        used, firsts, ends = [], [], []
        for i, tr in enumerate(trajs):
            ok = np.flatnonzero(np.all(np.isfinite(tr.hand), axis=1))
            if ok.size:
                used.append(i)
                firsts.append(tr.hand[ok[0]])
                ends.append(tr.hand[ok[-1]])
        if not used:
            raise ValueError("no trajectory has a finite hand frame")
        labels = np.array([trajs[i].target for i in used])
        return cls(used, labels, np.array(firsts), np.array(ends))


def _n_targets(labels: np.ndarray, base: Layout | None) -> int:
    if labels.min() < 0:
        raise ValueError(f"negative target index {int(labels.min())}")
    k = base.n_targets if base is not None else int(labels.max()) + 1
    if base is None and k < 2:
        raise ValueError("reaches to at least 2 targets are needed to fit a layout")
    if labels.max() >= k:
        raise ValueError(
            f"target {int(labels.max())} out of range for base layout with {k} targets"
        )
    return k


def _rms_xy(points: np.ndarray, centre: np.ndarray) -> float:
    """RMS horizontal distance (m) of (N, 3) `points` from `centre`."""
    return math.sqrt(np.mean(np.sum((points[:, :2] - centre[:2]) ** 2, axis=1)))


def _fit_targets(ends: _EndPoints, k: int, base: Layout | None) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) targets at the mean end points and (K,) radii (base values where no reach ends)."""
    targets = np.array(base.targets) if base is not None else np.zeros((k, 3))
    spread = np.full(k, np.nan)
    for j in range(k):
        sel = ends.labels == j
        if not sel.any():
            if base is None:
                raise ValueError(
                    f"no reach to target {j}: target labels must be 0..K-1 with reaches to each "
                    f"(got {sorted(set(ends.labels.tolist()))})"
                )
            continue
        targets[j] = ends.ends[sel].mean(axis=0)
        spread[j] = _rms_xy(ends.ends[sel], targets[j])
    d = np.linalg.norm(targets[:, None, :2] - targets[None, :, :2], axis=-1)
    np.fill_diagonal(d, np.inf)
    radius = np.clip(2.0 * np.nan_to_num(spread, nan=0.015), 0.02, 0.10)
    radius = np.minimum(radius, 0.5 * d.min(axis=1))
    if base is not None:
        radius = np.where(np.isnan(spread), base.target_radius_m, radius)
    return targets, radius


def _target_names(trajs: list[ReachTrajectory], used: list[int], k: int) -> list[str]:
    """Each target's consistent ``meta['target_name']``, else ``target_<k>`` (for all of them
    when two would clash)."""
    names = []
    for j in range(k):
        got = {trajs[i].meta.get("target_name") for i in used if trajs[i].target == j}
        if len(got) == 1 and isinstance(next(iter(got)), str):
            names.append(str(next(iter(got))))
        else:
            names.append(f"target_{j}")
    if len(set(names)) != k:
        names = [f"target_{j}" for j in range(k)]
    return names


@dataclass(frozen=True)
class _Starts:
    """Fitted starts: (S, 3) points, one radius (m), the reaches of each start, free or not."""

    points: np.ndarray
    radius: float
    groups: list[np.ndarray]
    free: bool


def _fit_starts(trajs: list[ReachTrajectory], ends: _EndPoints, base: Layout | None) -> _Starts:
    slabels = np.array([trajs[i].start for i in ends.used])
    firsts = ends.firsts
    if bool(np.all(slabels < 0)):
        points = firsts.mean(axis=0, keepdims=True)
        radius = max(0.03, _rms_xy(firsts, points[0]))
        return _Starts(points, radius, [np.ones(len(ends.used), dtype=bool)], True)
    n_s = int(slabels.max()) + 1
    if base is not None and base.n_starts >= n_s:
        n_s = base.n_starts
    points = np.zeros((n_s, 3))
    groups = []
    rms = [0.0]
    for s in range(n_s):
        sel = slabels == s
        groups.append(sel)
        if sel.any():
            points[s] = firsts[sel].mean(axis=0)
            rms.append(_rms_xy(firsts[sel], points[s]))
        elif base is not None and s < base.n_starts:
            points[s] = base.starts[s]
        else:
            raise ValueError(f"no reach from start {s}: start labels must be 0..S-1 or -1")
    return _Starts(points, max(0.03, max(rms)), groups, False)


def _human_bases(
    trajs: list[ReachTrajectory], used: list[int], starts: _Starts, u: np.ndarray, hand_side: str
) -> np.ndarray:
    """(S, 3) floor points of the person per start: under the mean shoulder midpoint at the first
    frame with both shoulders, else behind the start (away from `u`, the unit direction from the
    person to the targets) and towards the body's middle."""
    bases = np.zeros((len(starts.points), 3))
    for s, sel in enumerate(starts.groups):
        shoulders = []
        for i in np.flatnonzero(sel):
            j = trajs[used[i]].joints
            if j is not None:
                mid = 0.5 * (j[:, _SHOULDER_L] + j[:, _SHOULDER_R])
                ok = np.flatnonzero(np.all(np.isfinite(mid), axis=1))
                if ok.size:
                    shoulders.append(mid[ok[0], :2])
        if shoulders:
            bases[s, :2] = np.mean(shoulders, axis=0)
        else:  # as in sort_bins: 23 cm behind the hand start, 17 cm towards the body's middle
            side = 1.0 if hand_side == "right" else -1.0
            left = np.array([-u[1], u[0]])
            bases[s, :2] = starts.points[s, :2] - _BASE_BEHIND_M * u + side * _BASE_SIDE_M * left
    return bases
