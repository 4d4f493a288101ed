"""Ergonomic workload proxies: the tolerance index TI = α·PWL + MWL (MEDIRL, Mitra et al.,
Eq. 12, after Liu et al.), with α = 0.569.

- PWL, physical workload, on the Strain Index scale (Moore & Garg 1995): the product of six
  multipliers, each read off a 1–5 rating. The ratings are computed here from kinematics
  (continuous, interpolated between the published multiplier table's rows) instead of an
  observer's judgement:

  - intensity (IEM 1, 3, 6, 9, 13): peak reach ratio (hand distance / arm length) and lean;
  - duration of exertion (DEM 0.5, 1, 1.5, 2, 3): time with the arm extended (ratio > 0.6);
  - efforts per minute (EMM 0.5, 1, 1.5, 2, 3): 60 / (reach duration + 2 s cycle overhead);
  - posture (HWM 1, 1, 1.5, 2, 3): peak shoulder elevation (upper arm above hanging);
  - speed of work (SWM 1, 1, 1, 1.5, 2): peak hand speed;
  - duration per day (DDM): not observable, fixed at the 1–2 h/day row (0.5).

  A longer reach (higher reach ratio, more lean, longer extension) raises every term.

- MWL, mental workload, on the NASA-TLX 0–100 scale, from the robot's behaviour:
  ``MWL = 100 - (100 - 20)·exp(-L)`` with the load
  ``L = 1.0·wrong_commits + 0.4·recommits + 1.0·wait_fraction + 0.6·near_misses``, where
  ``wait_fraction = wait_s / duration_s``. A robot that commits right, once, without making the
  person wait or coming close sits at the baseline demand of 20 (the paper's handovers with good
  prediction); each wrong commit, re-commit, wait or near miss raises it toward 100.
"""

from __future__ import annotations

import numpy as np

from human_models.body import BodyModel, BodyMotion
from human_models.data import JOINT_NAMES

#: weight of the physical workload in TI (MEDIRL Eq. 12, after Liu et al.)
ALPHA_TI = 0.569

_RATINGS = np.arange(1.0, 6.0)
_IEM = np.array([1.0, 3.0, 6.0, 9.0, 13.0])  # Moore & Garg 1995, Table 2
_DEM = np.array([0.5, 1.0, 1.5, 2.0, 3.0])
_EMM = np.array([0.5, 1.0, 1.5, 2.0, 3.0])
_HWM = np.array([1.0, 1.0, 1.5, 2.0, 3.0])
_SWM = np.array([1.0, 1.0, 1.0, 1.5, 2.0])
_DDM = 0.5
_HAND = {"right": JOINT_NAMES.index("hand_r"), "left": JOINT_NAMES.index("hand_l")}

MWL_BASELINE = 20.0


def _rating(x: float, lo: float, hi: float) -> float:
    """Map x linearly from [lo, hi] onto the rating range [1, 5] (clipped)."""
    return float(1.0 + 4.0 * np.clip((x - lo) / (hi - lo), 0.0, 1.0))


def strain_index_ratings(motion: BodyMotion, t: np.ndarray, body: BodyModel) -> dict[str, float]:
    """The five continuous SI ratings (1–5) of one reach at times `t` (s); see the module
    docstring. The kinematic ranges mapped onto 1–5 are our choices."""
    t = np.asarray(t, dtype=np.float64)
    ratio = np.asarray(motion.reach_ratio)
    lean = np.asarray(motion.trunk_lean_rad)
    dt = np.diff(t, append=t[-1]) if t.size > 1 else np.zeros(1)
    hand = motion.joints[:, _HAND[body.hand_side]]
    speed = (
        np.linalg.norm(np.diff(hand, axis=0), axis=1) / np.diff(t) if t.size > 1 else np.zeros(1)
    )
    duration = float(t[-1] - t[0])
    intensity = _rating(float(ratio.max()), 0.3, 0.95) + _rating(float(lean.max()), 0.0, 0.6) - 1.0
    return {
        "intensity": min(intensity, 5.0),
        "duration": _rating(float(dt[ratio > 0.6].sum()), 0.0, 2.0),
        "efforts": _rating(60.0 / (duration + 2.0), 4.0, 20.0),
        "posture": _rating(float(np.max(motion.shoulder_elevation_rad)), 0.0, np.pi / 2),
        "speed": _rating(float(speed.max()), 0.5, 2.0),
    }


def physical_workload(motion: BodyMotion, t: np.ndarray, body: BodyModel) -> float:
    """PWL of one reach on the Strain Index scale (dimensionless, ≥ 0.125)."""
    r = strain_index_ratings(motion, t, body)
    return float(
        np.interp(r["intensity"], _RATINGS, _IEM)
        * np.interp(r["duration"], _RATINGS, _DEM)
        * np.interp(r["efforts"], _RATINGS, _EMM)
        * np.interp(r["posture"], _RATINGS, _HWM)
        * np.interp(r["speed"], _RATINGS, _SWM)
        * _DDM
    )


def mental_workload(
    *,
    wrong_commits: int,
    recommits: int,
    wait_s: float,
    near_misses: int,
    duration_s: float,
) -> float:
    """MWL on the NASA-TLX 0–100 scale from the robot's behaviour (module docstring)."""
    if min(wrong_commits, recommits, near_misses) < 0 or wait_s < 0:
        raise ValueError("counts and wait_s must be non-negative")
    wait_fraction = wait_s / max(duration_s, 1e-6)
    load = 1.0 * wrong_commits + 0.4 * recommits + 1.0 * wait_fraction + 0.6 * near_misses
    return float(100.0 - (100.0 - MWL_BASELINE) * np.exp(-load))


def tolerance_index(pwl: float, mwl: float, alpha: float = ALPHA_TI) -> float:
    """TI = α·PWL + MWL (MEDIRL Eq. 12)."""
    return float(alpha * pwl + mwl)
