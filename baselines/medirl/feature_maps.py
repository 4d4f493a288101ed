"""MEDIRL's goal-conditioned state features (Mitra et al., Sec. III-B, Eqs. 3–5).

Per target G and cell s: the detour ``f_d`` (Eq. 3), the velocity term ``f_v = -(v_des - v)²``
(Eqs. 4–5) and the squared acceleration and jerk, the kinematics being kernel-smoothed means of
the demonstrations near s; every feature is min–max normalised to [0, 1] over the maps.

Units: metres, seconds.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.medirl.mdp import Grid
from baselines.retracking import path_kinematics

N_FEATURES = 4  # distance, velocity, acceleration, jerk (Sec. III-B)


def fit_desired_velocity(dist_to_end_m: np.ndarray, speed_mps: np.ndarray) -> np.ndarray:
    """(a, b, c) of Eq. 4, ``v_des(X) = aX² + bX + c``, by least squares (paper Table I: the
    quadratic fits best)."""
    return np.polyfit(np.asarray(dist_to_end_m), np.asarray(speed_mps), 2)


def kernel_map(
    centers: np.ndarray, points: np.ndarray, values: np.ndarray, bandwidth_m: float
) -> np.ndarray:
    """(S,) Nadaraya–Watson mean of `values` (N,) at points (N, 2), evaluated at cell centres
    (S, 2) with a Gaussian kernel; far from all points it tends to the nearest point's value."""
    d2 = ((centers[:, None, :] - points[None, :, :]) ** 2).sum(-1)
    logw = -d2 / (2.0 * bandwidth_m**2)
    logw -= logw.max(axis=1, keepdims=True)
    w = np.exp(logw)
    return (w @ values) / w.sum(axis=1)


def detour_feature(
    centers: np.ndarray, start_xy: np.ndarray, goals_xy: np.ndarray, scale_m: float
) -> np.ndarray:
    """(K, S) Eq. 3, ``exp(-(|s - s0| + |s - G| - |s0 - G|) / scale_m)``."""
    d0 = np.linalg.norm(centers - start_xy, axis=1)[None, :]
    dg = np.linalg.norm(centers[None, :, :] - goals_xy[:, None, :], axis=2)
    straight = np.linalg.norm(goals_xy - start_xy, axis=1)[:, None]
    return np.exp(-(d0 + dg - straight) / scale_m)


def normalize_features(raw: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Min–max normalisation of raw features (..., 4) with the maps' range `lo`–`hi` (4,),
    clipped to [0, 1]."""
    return np.clip((raw - lo) / np.maximum(hi - lo, 1e-12), 0.0, 1.0)


@dataclass(frozen=True)
class FeatureMaps:
    """The per-goal feature maps of a grid and what observed frames are normalised with.

    Attributes:
        vdes: (3,) coefficients (a, b, c) of Eq. 4.
        lo, hi: (4,) range of the raw features over the maps (min–max normalisation).
        features: (K, S, 4) normalised features of every goal and cell, in [0, 1].
        dist_goal: (K, S) distance of each cell centre to each goal, metres.
        start_xy: (2,) mean start of the demonstrations, metres (s0 of Eq. 3).
    """

    vdes: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    features: np.ndarray
    dist_goal: np.ndarray
    start_xy: np.ndarray


def _kinematics(expert: list[np.ndarray], kin_window: int, dt: float) -> tuple[np.ndarray, ...]:
    """Positions (N, 2), speed (N,) m/s, squared acceleration (N,) and jerk (N,), distance to the
    reach's end (N,) m, of every frame of the demonstrations the causal estimator of streaming
    covers (`path_kinematics`)."""
    pts, speed, acc2, jerk2, x_end = [], [], [], [], []
    for p in expert:
        ok, v, a, j = path_kinematics(p, kin_window, dt)
        pts.append(p[ok])
        speed.append(np.linalg.norm(v[ok], axis=1))
        acc2.append((a[ok] ** 2).sum(1))
        jerk2.append((j[ok] ** 2).sum(1))
        x_end.append(np.linalg.norm(p[ok] - p[-1], axis=1))
    pts_a, speed_a, acc2_a = np.vstack(pts), np.concatenate(speed), np.concatenate(acc2)
    jerk2_a, x_end_a = np.concatenate(jerk2), np.concatenate(x_end)
    if len(speed_a) < 3:
        raise ValueError(
            f"too few frames for kin_window={kin_window}: use longer reaches or a "
            "smaller kin_window"
        )
    return pts_a, speed_a, acc2_a, jerk2_a, x_end_a


def feature_maps(
    expert: list[np.ndarray],
    grid: Grid,
    goals_xy: np.ndarray,
    *,
    kin_window: int,
    dt: float,
    bandwidth_m: float,
    detour_scale_m: float,
) -> FeatureMaps:
    """The feature maps of `grid` for goals (K, 2) from demonstrations (each (T, 2), metres,
    sampled every `dt` seconds); `kin_window` frames per kinematics fit, `bandwidth_m` the
    kernel of the kinematics maps, `detour_scale_m` the ℓ of Eq. 3."""
    k = len(goals_xy)
    centers = grid.centers()
    pts_a, speed_a, acc2_a, jerk2_a, x_end_a = _kinematics(expert, kin_window, dt)
    # Eq. 4: desired speed against the distance to the end point
    vdes = fit_desired_velocity(x_end_a, speed_a)
    # v(s), a(s), j(s) of Eq. 5 and Sec. III-B: kernel means of all demonstrations near s
    # (goal-agnostic: the goal enters through X_G(s) in Eq. 5 and through Eq. 3)
    maps = np.stack(
        [
            kernel_map(centers, pts_a, vals, bandwidth_m)[None].repeat(k, 0)
            for vals in (speed_a, acc2_a, jerk2_a)
        ]
    )
    start_xy = np.mean([p[0] for p in expert], axis=0)
    dist_goal = np.linalg.norm(centers[None] - goals_xy[:, None], axis=2)  # (K, S)
    raw = np.zeros((k, grid.n_states, N_FEATURES))
    raw[..., 0] = detour_feature(centers, start_xy, goals_xy, detour_scale_m)
    raw[..., 1] = -((np.polyval(vdes, dist_goal) - maps[0]) ** 2)  # Eq. 5
    raw[..., 2] = maps[1]
    raw[..., 3] = maps[2]
    # min-max normalisation over the maps; observed per-frame values are clipped to it
    lo = raw.reshape(-1, N_FEATURES).min(axis=0)
    hi = raw.reshape(-1, N_FEATURES).max(axis=0)
    return FeatureMaps(vdes, lo, hi, normalize_features(raw, lo, hi), dist_goal, start_xy)
