"""Joint motion for the forecasters: the DCT basis, padding, gap filling, the training windows
cut from continuous task sequences, and the zero-velocity forecast.

Coordinates: metres; windows are local to the neck of their last history frame (see
`baselines.forecast_baselines`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from human_models import N_JOINTS, ReachDataset

#: index of the neck in `human_models.JOINT_NAMES`: the origin of local coordinates
NECK = 0
#: indices of hand_l / hand_r in `human_models.JOINT_NAMES`
HAND_JOINT = {"left": 9, "right": 10}


def dct_matrix(n: int) -> np.ndarray:
    """(n, n) orthonormal DCT-II basis D (rows = basis trajectories), float64.

    ``D[k, i] = c_k cos(π (2i + 1) k / (2n))`` with ``c_0 = sqrt(1/n)``, ``c_k = sqrt(2/n)``;
    ``D @ x`` equals ``scipy.fft.dct(x, type=2, norm="ortho", axis=0)`` and ``D.T @ D = I``
    (FST-Trans Eqs. 1–2: Y = D X, X = Dᵀ Y).
    """
    if n < 1:
        raise ValueError(f"DCT size must be >= 1, got {n}")
    k = np.arange(n)[:, None]
    i = np.arange(n)[None, :]
    d = np.sqrt(2.0 / n) * np.cos(np.pi * (2 * i + 1) * k / (2 * n))
    d[0] /= np.sqrt(2.0)
    return d


def pad_history(history: np.ndarray, horizon: int) -> np.ndarray:
    """(H + F, ...) the history (H, ...) followed by F copies of its last frame (FST-Trans
    Sec. 3.3: X̃ = (x_1, …, x_H, …, x_H))."""
    history = np.asarray(history)
    tail = np.repeat(history[-1:], horizon, axis=0)
    return np.concatenate([history, tail], axis=0)


def fill_missing(joints: np.ndarray) -> np.ndarray:
    """(T, J, 3) copy with NaN entries replaced by the joint's previous valid value (leading
    NaNs by the first valid one); all-NaN joints stay NaN."""
    out = np.array(joints, dtype=np.float64, copy=True)
    bad = ~np.isfinite(out)
    if not bad.any():
        return out
    t_idx = np.arange(out.shape[0])
    for j in range(out.shape[1]):
        for c in range(out.shape[2]):
            col = out[:, j, c]
            ok = ~bad[:, j, c]
            if not ok.any() or ok.all():
                continue
            last = np.maximum.accumulate(np.where(ok, t_idx, -1))
            first = int(np.flatnonzero(ok)[0])
            last[last < 0] = first
            out[:, j, c] = col[last]
    return out


def sequence_motions(dataset: ReachDataset) -> list[np.ndarray]:
    """The continuous joint motions of a dataset, each (T, 13, 3) in metres, world frame.

    Reaches sharing ``meta["sequence"]`` (and subject) are concatenated in ``meta["step"]``
    order (the task sequences of `human_models.synthesis`); a reach without
    ``meta["sequence"]`` is a motion of its own. Where a reach starts exactly where the
    previous one ended (the same instant, hand within 1 mm), its first frame is dropped so the
    seam is not a standstill frame. Missing values are filled forward (`fill_missing`).
    Order: by (subject, sequence), then reaches without a sequence in dataset order —
    deterministic.

    Raises:
        ValueError: when a reach has no joints (forecasters need the 13-joint skeleton).
    """
    groups: dict[tuple[str, str], list[tuple[int, Any]]] = {}
    singles: list[np.ndarray] = []
    for i, tr in enumerate(dataset):
        if tr.joints is None:
            raise ValueError(
                f"reach {i} of the dataset has no joints; joint forecasters need the 13-joint "
                "skeleton (ReachTrajectory.joints): synthesize the data or use a sensor that "
                "tracks the body"
            )
        if "sequence" in tr.meta:
            key = (tr.subject, str(tr.meta["sequence"]))
            groups.setdefault(key, []).append((int(tr.meta.get("step", i)), tr))
        else:
            singles.append(fill_missing(tr.joints))
    motions = []
    for key in sorted(groups):
        parts: list[np.ndarray] = []
        prev_hand: np.ndarray | None = None
        for _, tr in sorted(groups[key], key=lambda st: st[0]):
            j = tr.joints
            if (
                prev_hand is not None
                and np.all(np.isfinite(tr.hand[0]))
                and float(np.linalg.norm(tr.hand[0] - prev_hand)) < 1e-3
                and len(tr) > 1
            ):
                j = j[1:]
            parts.append(j)
            prev_hand = tr.hand[-1]
        motions.append(fill_missing(np.concatenate(parts, axis=0)))
    return motions + singles


def motion_windows(
    motions: Sequence[np.ndarray], history: int, horizon: int, stride: int = 1
) -> np.ndarray:
    """(N, H + F, 13, 3) sliding windows in local coordinates (origin: the neck of frame H-1).

    A motion shorter than H + F gives one window, padded at the end with its last frame (the
    person at rest). Windows with NaN left (a joint never seen) are skipped.
    """
    if history < 1 or horizon < 1 or stride < 1:
        raise ValueError("history, horizon and stride must be >= 1")
    n = history + horizon
    out = []
    for m in motions:
        if len(m) < n:
            m = pad_history(m, n - len(m))
        for s in range(0, len(m) - n + 1, stride):
            w = m[s : s + n] - m[s + history - 1, NECK]
            if np.all(np.isfinite(w)):
                out.append(w)
    if not out:
        return np.zeros((0, n, N_JOINTS, 3))
    return np.stack(out)


# ------------------------------------------------------------------------------------------------
# zero velocity
# ------------------------------------------------------------------------------------------------
def zero_velocity(history: np.ndarray, horizon: int) -> np.ndarray:
    """(F, J, 3) the last pose of ``history`` (H, J, 3) held for ``horizon`` frames."""
    history = np.asarray(history, dtype=np.float64)
    return np.repeat(history[-1:], horizon, axis=0)
