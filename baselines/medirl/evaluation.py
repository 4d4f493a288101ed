"""The paper's evaluation measures for MEDIRL (Mitra et al., Sec. V and Fig. 3a).

Units: metres.
"""

from __future__ import annotations

import numpy as np

from baselines.features import fill_gaps


def distance_fraction(hand_true: np.ndarray) -> np.ndarray:
    """(T,) fraction of the straight start→end distance covered at each frame: the projection
    of ``p_t - p_0`` on the unit start→end direction over ``|p_end - p_0|``, running maximum,
    clipped to [0, 1] (the paper's "fraction of task completed", Sec. V)."""
    h = fill_gaps(hand_true, min_valid=1)
    d = h[-1] - h[0]
    length = float(np.linalg.norm(d))
    if length <= 0:
        return np.ones(len(h))
    frac = (h - h[0]) @ d / length**2
    return np.clip(np.maximum.accumulate(frac), 0.0, 1.0)


def forecast_dtw_cost(forecast: np.ndarray, truth: np.ndarray) -> float:
    """Mean Euclidean distance (m) along the optimal DTW alignment of a forecast (F, 3) and the
    true remainder (R, 3): the summed Euclidean cost of the best warping path over its length
    (the paper's Fig. 3a uses DTW with Euclidean distance; `baselines.dtw` does the alignment)."""
    from baselines.dtw import backtrack, dtw_accumulated, sqeuclidean_cost

    a = np.asarray(forecast, dtype=np.float64)
    b = np.asarray(truth, dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        raise ValueError("forecast_dtw_cost needs non-empty forecast and truth")
    d = dtw_accumulated(np.sqrt(sqeuclidean_cost(a, b)))
    return float(d[-1, -1]) / len(backtrack(d))
