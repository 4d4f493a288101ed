"""Minimum-jerk hand paths (Flash & Hogan, "The coordination of arm movements", J. Neurosci.
1985): point to point, through one via point (two quintic pieces, continuous up to the fourth
derivative at the via point, at rest at both ends), and from a moving state to rest (a
re-target mid-reach). Metres and seconds.
"""

from __future__ import annotations

import math

import numpy as np


def minimum_jerk(p0: np.ndarray, p1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Minimum-jerk point-to-point path at normalized times `s` in [0, 1] (Flash & Hogan 1985):
    p0 + (p1 - p0)(10s³ - 15s⁴ + 6s⁵). Returns (len(s), D)."""
    s = np.clip(np.asarray(s, dtype=np.float64), 0.0, 1.0)[:, None]
    shape = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
    return np.asarray(p0)[None, :] + (np.asarray(p1) - np.asarray(p0))[None, :] * shape


def _via_coefficients(
    p0: np.ndarray, pv: np.ndarray, p1: np.ndarray, duration_s: float, via_time_s: float
) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients (6, D) of the two quintics of the via-point minimum-jerk path.

    Piece 1 on [0, t1] and piece 2 on [t1, T], each in local time; conditions: rest at both ends
    (position, velocity, acceleration), both pieces through the via point, and velocity,
    acceleration, jerk and snap continuous at t1 (Flash & Hogan 1985, Appendix).
    """
    t1, t2 = via_time_s, duration_s - via_time_s

    def rows(tau: float) -> np.ndarray:
        # derivatives 0..4 of [1, t, t², t³, t⁴, t⁵] at t = tau
        pw = np.array([tau**k for k in range(6)])
        out = np.zeros((5, 6))
        for d in range(5):
            for k in range(d, 6):
                out[d, k] = math.factorial(k) / math.factorial(k - d) * pw[k - d]
        return out

    a = np.zeros((12, 12))
    r0, r1, r2 = rows(0.0), rows(t1), rows(t2)
    a[0:3, 0:6] = r0[0:3]  # piece 1 at rest at p0
    a[3, 0:6] = r1[0]  # piece 1 reaches the via point
    a[4, 6:12] = r0[0]  # piece 2 starts at the via point
    a[5:9, 0:6] = r1[1:5]  # continuity of derivatives 1..4
    a[5:9, 6:12] = -r0[1:5]
    a[9:12, 6:12] = r2[0:3]  # piece 2 at rest at p1
    b = np.zeros((12, p0.size))
    b[0], b[3], b[4], b[9] = p0, pv, pv, p1
    coef = np.linalg.solve(a, b)
    return coef[0:6], coef[6:12]


def via_point_path(
    p0: np.ndarray,
    pv: np.ndarray,
    p1: np.ndarray,
    duration_s: float,
    via_time_s: float,
    t: np.ndarray,
) -> np.ndarray:
    """Minimum-jerk path from rest at p0 through pv (at `via_time_s`) to rest at p1.

    Args:
        t: (T,) times in seconds in [0, duration_s].
    Returns:
        (T, 3) positions in metres.
    """
    c1, c2 = _via_coefficients(
        np.asarray(p0, float), np.asarray(pv, float), np.asarray(p1, float), duration_s, via_time_s
    )
    t = np.asarray(t, dtype=np.float64)
    first = t <= via_time_s
    tau = np.where(first, t, t - via_time_s)
    powers = tau[:, None] ** np.arange(6)[None, :]
    return np.where(first[:, None], powers @ c1, powers @ c2)


def minimum_jerk_retarget(
    p0: np.ndarray,
    v0: np.ndarray,
    a0: np.ndarray,
    p1: np.ndarray,
    duration_s: float,
    t: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-jerk path from an arbitrary state (p0, v0, a0) to rest at p1 in `duration_s`.

    The quintic that minimizes jerk with these six boundary conditions (Flash & Hogan 1985); used
    when a person re-targets mid-reach (e.g. to meet the robot's gripper at a handover point).

    Args:
        t: (n,) times in seconds since the switch, clipped to [0, duration_s].
    Returns:
        positions (n, 3) in metres and velocities (n, 3) in m/s.
    """
    if duration_s <= 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    p0, v0, a0, p1 = (np.asarray(x, dtype=np.float64) for x in (p0, v0, a0, p1))
    T = duration_s
    d = p1 - p0 - v0 * T - 0.5 * a0 * T**2
    # c3..c5 from the end conditions p(T) = p1, v(T) = 0, a(T) = 0
    m = np.array(
        [[T**3, T**4, T**5], [3 * T**2, 4 * T**3, 5 * T**4], [6 * T, 12 * T**2, 20 * T**3]]
    )
    rhs = np.stack([d, -v0 - a0 * T, -a0])
    c345 = np.linalg.solve(m, rhs)
    tt = np.clip(np.asarray(t, dtype=np.float64), 0.0, T)[:, None]
    pos = p0 + v0 * tt + 0.5 * a0 * tt**2 + c345[0] * tt**3 + c345[1] * tt**4 + c345[2] * tt**5
    vel = v0 + a0 * tt + 3 * c345[0] * tt**2 + 4 * c345[1] * tt**3 + 5 * c345[2] * tt**4
    return pos, vel
