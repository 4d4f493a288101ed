"""What the network reads: a filtered hand state, the reach frame and the target tokens.

Every input is a difference of positions (hand minus the reach's first hand position, target
minus hand), expressed in the *reach frame*: origin at the first valid hand position, x along
the horizontal direction from there to the targets' centroid, z up. Translating the whole scene
and the person together, or turning both about the vertical, changes no input.

`HandFilter` is a constant-velocity Kalman filter per axis (white-acceleration model, Bar-Shalom
et al., "Estimation with Applications to Tracking and Navigation", 2001, Sec. 6.2.2) on the
frame times in seconds: a dropout (NaN) frame only predicts, an outlier (χ² gate on the
innovation) is skipped. ``kind="raw"`` replaces it with plain frame differences (an ablation).

Units: metres, seconds; network inputs are divided by the length unit ``scale_m``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

#: features per GRU step (`hand_features`) and per target token (`token_features`)
N_HAND = 9
N_TOKEN = 16
#: elapsed time fed to the GRU is clipped here, seconds (reaches with their dwell last < 3 s)
T_MAX_S = 3.0


@dataclass
class FilterState:
    """The filtered hand after one frame: position (3,) m, velocity (3,) m/s, position std m."""

    pos: np.ndarray
    vel: np.ndarray
    pos_std: float


class HandFilter:
    """Filtered hand position and velocity from noisy frames with dropouts (module docstring).

    Args:
        kind: ``kalman`` or ``raw``.
        noise_m: measurement noise std per axis, metres.
        accel_psd: white-acceleration spectral density q, m²/s³.
        gate_chi2: χ² (3 dof) threshold of the innovation; larger ones are skipped.
        max_rejects: after this many skipped frames in a row the next one is accepted.
    """

    def __init__(
        self,
        kind: str = "kalman",
        noise_m: float = 0.01,
        accel_psd: float = 20.0,
        gate_chi2: float = 16.27,
        max_rejects: int = 3,
    ) -> None:
        self.kind = kind
        self.r = float(noise_m) ** 2
        self.q = float(accel_psd)
        self.gate = float(gate_chi2)
        self.max_rejects = int(max_rejects)
        self.reset()

    def reset(self) -> None:
        """Forget the reach (the next valid frame starts the filter)."""
        self.t: float | None = None
        self.x = np.zeros((2, 3))
        self.P = np.zeros((2, 2))
        self.rejects = 0

    @property
    def started(self) -> bool:
        """True once a valid frame was seen."""
        return self.t is not None

    def step(self, t: float, hand: np.ndarray) -> FilterState | None:
        """Take the frame at time `t` (s); `hand` (3,) m, NaN for a dropout. None before the
        first valid frame."""
        valid = bool(np.all(np.isfinite(hand)))
        if self.t is None:
            if not valid:
                return None
            self.t = float(t)
            self.x = np.stack([np.asarray(hand, dtype=np.float64), np.zeros(3)])
            # at motion onset the hand is nearly at rest: velocity std 0.3 m/s
            self.P = np.diag([self.r, 0.09])
            return self.state()
        if self.kind == "raw":
            return self._raw(t, hand, valid)
        dt = max(float(t) - self.t, 0.0)
        self.t = float(t)
        F = np.array([[1.0, dt], [0.0, 1.0]])
        Q = self.q * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q
        if valid:
            s = self.P[0, 0] + self.r
            innov = np.asarray(hand, dtype=np.float64) - self.x[0]
            if float(innov @ innov) / s > self.gate and self.rejects < self.max_rejects:
                self.rejects += 1
            else:
                self.rejects = 0
                k = self.P[:, 0] / s
                self.x = self.x + np.outer(k, innov)
                self.P = self.P - np.outer(k, self.P[0])
        return self.state()

    def _raw(self, t: float, hand: np.ndarray, valid: bool) -> FilterState:
        """Frame differences: the newest valid position and its difference quotient."""
        if valid:
            p = np.asarray(hand, dtype=np.float64)
            dt = float(t) - self.t  # type: ignore[operator]
            if dt > 0:
                self.x = np.stack([p, (p - self.x[0]) / dt])
            self.t = float(t)
        return self.state()

    def state(self) -> FilterState:
        """The current estimate."""
        std = float(np.sqrt(max(self.P[0, 0], 0.0))) if self.kind == "kalman" else 0.0
        return FilterState(self.x[0].copy(), self.x[1].copy(), std)


def reach_frame(p0: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(3, 3) rotation from world axes to the reach frame: rows x (horizontal, from `p0` to
    the centroid of `targets`; world x when they are above each other), y, z (up)."""
    d = np.asarray(targets, dtype=np.float64).mean(axis=0) - np.asarray(p0, dtype=np.float64)
    d[2] = 0.0
    n = float(np.linalg.norm(d))
    ex = d / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])
    ez = np.array([0.0, 0.0, 1.0])
    return np.stack([ex, np.cross(ez, ex), ez])


def hand_features(
    d: np.ndarray, v: np.ndarray, pos_std: np.ndarray, t: np.ndarray, scale_m: float
) -> np.ndarray:
    """(..., N_HAND) GRU inputs: displacement from the first hand position (reach frame, in
    `scale_m`), velocity (m/s), speed, elapsed time (s, clipped at `T_MAX_S`), position std."""
    speed = np.linalg.norm(v, axis=-1, keepdims=True)
    tt = np.minimum(np.asarray(t, dtype=np.float64), T_MAX_S)[..., None]
    return np.concatenate(
        [d / scale_m, v, speed, tt, np.asarray(pos_std)[..., None] / scale_m], axis=-1
    ).astype(np.float32)


def token_features(
    t0: torch.Tensor, d: torch.Tensor, v: torch.Tensor, scale_m: float
) -> torch.Tensor:
    """(..., K, N_TOKEN) target tokens.

    Args:
        t0: (..., K, 3) targets minus the first hand position, reach frame, metres.
        d: (..., 3) hand minus the first hand position, reach frame, metres.
        v: (..., 3) hand velocity, reach frame, m/s.

    Per target: its offset from the hand and from the start (and their lengths), the cosine
    between the velocity and the direction to it, the cosine between the displacement and the
    start's direction to it, the progress along and the distance from the straight start–target
    line, the distance of the target from the hand's constant-velocity path over the next second
    (MEDIRL's CM baseline, Mitra et al. Sec. V), and the last three relative to the best target.
    Lengths in units of `scale_m`.
    """
    s = float(scale_m)
    rel0 = t0 / s
    dd = (d / s).unsqueeze(-2)
    vv = (v / s).unsqueeze(-2)
    rel = rel0 - dd
    dist = rel.norm(dim=-1, keepdim=True)
    dist0 = rel0.norm(dim=-1, keepdim=True).clamp_min(1e-6)
    speed = vv.norm(dim=-1, keepdim=True)
    moved = dd.norm(dim=-1, keepdim=True)
    # cosines fade to 0 when the hand is still (5 cm/s) or has not moved (1 cm)
    cos_v = (rel * vv).sum(-1, keepdim=True) / (dist * speed + 1e-9) * (speed / (speed + 0.05 / s))
    cos_0 = (
        (dd * rel0).sum(-1, keepdim=True) / (moved * dist0 + 1e-9) * (moved / (moved + 0.01 / s))
    )
    prog = (dd * rel0).sum(-1, keepdim=True) / dist0**2
    perp = (dd - prog * rel0).norm(dim=-1, keepdim=True)
    seg2 = (vv * vv).sum(-1, keepdim=True)
    along = ((rel * vv).sum(-1, keepdim=True) / seg2.clamp_min(1e-9)).clamp(0.0, 1.0)
    cv = (rel - along * vv).norm(dim=-1, keepdim=True)
    feats = [rel, dist, rel0, dist0, cos_v, cos_0, prog, perp, cv]
    feats.append(dist - dist.amin(dim=-2, keepdim=True))
    feats.append(cv - cv.amin(dim=-2, keepdim=True))
    feats.append(cos_0 - cos_0.amax(dim=-2, keepdim=True))
    return torch.cat(feats, dim=-1)
