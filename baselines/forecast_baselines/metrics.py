"""Forecast errors (FST-Trans Sec. 4.2): MPJPE per future frame, MPJPE and FDE, in metres."""

from __future__ import annotations

import numpy as np


def mpjpe_per_frame(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(F,) mean per-joint position error at each future frame, metres.

    ``pred``, ``truth``: (..., F, J, 3); the mean runs over the leading axes and the joints.
    """
    pred, truth = np.asarray(pred), np.asarray(truth)
    if pred.shape != truth.shape:
        raise ValueError(f"pred {pred.shape} and truth {truth.shape} must have the same shape")
    err = np.linalg.norm(pred - truth, axis=-1)  # (..., F, J)
    return err.reshape(-1, err.shape[-2], err.shape[-1]).mean(axis=(0, 2))


def mpjpe(pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean per-joint position error (FST-Trans Sec. 4.2): mean L2 distance over future frames and
    joints, metres. Shapes (..., F, J, 3)."""
    return float(mpjpe_per_frame(pred, truth).mean())


def fde(pred: np.ndarray, truth: np.ndarray) -> float:
    """Final displacement error (FST-Trans Sec. 4.2): mean L2 distance over the joints at the
    last future frame, metres. Shapes (..., F, J, 3)."""
    return float(mpjpe_per_frame(pred, truth)[-1])
