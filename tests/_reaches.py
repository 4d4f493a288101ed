"""Hand-made reaches for the tests of the data modules (no synthesis): a minimum-jerk hand path
with a rigid 13-joint body around it."""

from __future__ import annotations

from typing import Any

import numpy as np

from human_models import ReachTrajectory


def rigid_body_reach(
    t: np.ndarray,
    p0: Any,
    p1: Any,
    *,
    offsets: np.ndarray,
    stretch: float,
    arm_angles: np.ndarray,
    **fields: Any,
) -> ReachTrajectory:
    """A minimum-jerk reach from `p0` to `p1` (m) at times `t` (s): joint j at
    ``hand + offsets[j] * (1 + stretch * progress)`` (a zero offset puts the joint on the hand);
    `fields` (target, subject, meta...) go to `ReachTrajectory`."""
    s = t / t[-1]
    prof = 10 * s**3 - 15 * s**4 + 6 * s**5
    hand = np.asarray(p0) + prof[:, None] * (np.asarray(p1) - np.asarray(p0))
    joints = hand[:, None, :] + offsets[None] * (1.0 + stretch * prof[:, None, None])
    return ReachTrajectory(t=t, hand=hand, joints=joints, arm_angles=arm_angles, **fields)
