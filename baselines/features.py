"""Feature extraction shared by the library-based predictors (PFT, GMM).

PFT (Pérez-D'Arpino & Shah 2015, Sec. III) uses either the position of the right hand "in the
coordinate frames of the targets" or all the arm DOFs (shoulder roll/pitch/yaw, elbow, hand
roll/pitch). Here the targets' frame is the world frame translated to the centroid of the layout's
targets (axes parallel to the world axes), so a library does not depend on where the table is.

``hand_start`` (an option, not the paper's default) uses the "dynamic" reference system PFT
Sec. III allows: the hand position relative to its first valid position in the reach, which
cancels the variability of the start posture.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from baselines.base import Frame
from human_models import Layout, ReachTrajectory

FeatureKind = Literal["hand", "hand_start", "arm"]
FEATURE_KINDS: tuple[str, ...] = ("hand", "hand_start", "arm")
#: number of features of each kind
FEATURE_DIMS: dict[str, int] = {"hand": 3, "hand_start": 3, "arm": 6}


def check_feature_kind(kind: str) -> None:
    """Raise `ValueError` for an unknown feature kind."""
    if kind not in FEATURE_KINDS:
        raise ValueError(f"unknown features {kind!r}; expected one of {FEATURE_KINDS}")


def targets_origin(layout: Layout) -> np.ndarray:
    """(3,) origin of the targets' frame: the centroid of the layout's targets (metres, world)."""
    return np.asarray(layout.targets, dtype=np.float64).mean(axis=0)


def trajectory_features(traj: ReachTrajectory, layout: Layout, kind: FeatureKind) -> np.ndarray:
    """(T, d) features of a reach; dropout frames are NaN rows.

    ``hand``: hand position in metres relative to `targets_origin` (d = 3);
    ``arm``: `ReachTrajectory.arm_angles` in radians (d = 6).
    """
    check_feature_kind(kind)
    if kind == "hand":
        return np.asarray(traj.hand, dtype=np.float64) - targets_origin(layout)
    if kind == "hand_start":
        hand = np.asarray(traj.hand, dtype=np.float64)
        ok = np.flatnonzero(np.all(np.isfinite(hand), axis=1))
        if ok.size == 0:
            raise ValueError("a reach has no valid (non-NaN) hand frame")
        return hand - hand[ok[0]]
    if traj.arm_angles is None:
        raise ValueError(
            "features='arm' needs ReachTrajectory.arm_angles, but a reach has none; use "
            "features='hand' or data with arm angles"
        )
    out = np.array(traj.arm_angles, dtype=np.float64)
    out[~np.all(np.isfinite(traj.hand), axis=1)] = np.nan  # a hand dropout drops the frame
    return out


def frame_features(frame: Frame, origin: np.ndarray, kind: FeatureKind) -> np.ndarray | None:
    """(d,) features of one frame, or None for a dropout frame (see `trajectory_features`)."""
    if kind == "hand":
        f = np.asarray(frame.hand, dtype=np.float64) - origin
    else:
        if frame.arm_angles is None:
            raise ValueError(
                "features='arm' needs Frame.arm_angles, but the frame has none; use "
                "features='hand' or a data source with arm angles"
            )
        f = np.asarray(frame.arm_angles, dtype=np.float64)
        if frame.is_dropout:
            return None
    if not np.all(np.isfinite(f)):
        return None
    return f


class FeatureStream:
    """Features of streamed frames (the online counterpart of `trajectory_features`)."""

    def __init__(self, layout: Layout, kind: FeatureKind) -> None:
        check_feature_kind(kind)
        self.kind = kind
        self.origin = targets_origin(layout)
        self.reset()

    def reset(self) -> None:
        """Start a new reach."""
        self._first: np.ndarray | None = None

    def __call__(self, frame: Frame) -> np.ndarray | None:
        """(d,) features of the frame, or None for a dropout frame."""
        if self.kind == "hand_start":
            if frame.is_dropout:
                return None
            hand = np.asarray(frame.hand, dtype=np.float64)
            if self._first is None:
                self._first = hand
            return hand - self._first
        return frame_features(frame, self.origin, self.kind)


def fill_gaps(x: np.ndarray, min_valid: int = 2) -> np.ndarray:
    """Linear interpolation over NaN rows of a (T, d) series (ends held at the nearest valid
    row). Raises `ValueError` when fewer than `min_valid` rows are valid (a row is valid when
    all its entries are finite)."""
    x = np.asarray(x, dtype=np.float64)
    ok = np.all(np.isfinite(x), axis=1)
    if ok.all():
        return x.copy()
    if ok.sum() < max(min_valid, 1):
        raise ValueError(
            f"the series has {int(ok.sum())} valid (non-NaN) frame(s), fewer than {min_valid}; "
            "drop this trajectory"
        )
    idx = np.arange(len(x))
    return np.column_stack([np.interp(idx, idx[ok], x[ok, i]) for i in range(x.shape[1])])
