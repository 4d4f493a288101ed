"""Calibration of the beliefs: the reliability diagram and the expected calibration error.

Every test frame contributes its confidence (the top probability of its belief) and whether the top
target is the true one (tie-aware, `leaderboard.protocol.offline.tie_correct`). Frames are binned by
confidence into `RELIABILITY_BINS` equal bins of [0, 1], a value on an edge in the lower bin, as
sklearn's ``calibration_curve(strategy="uniform")`` bins it. `reliability_sums` keeps per bin the
frame count and the sums of confidence and correctness, so reaches and seeds pool exactly;
`Reliability.of` turns the sums into the diagram and its ECE (Guo et al. 2017, "On Calibration of
Modern Neural Networks", Sec. 2, Eq. 3).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

#: equal-width confidence bins of the reliability diagram (Guo et al. 2017 use 10 to 15)
RELIABILITY_BINS = 10


def reliability_sums(
    confidence: ArrayLike, correct: ArrayLike, n_bins: int = RELIABILITY_BINS
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per confidence bin: the frame count, the sum of the confidences and the sum of the
    correctness, each (n_bins,), of frames with top probabilities `confidence` (T,) in [0, 1]
    and correctness `correct` (T,) in [0, 1].

    Raises:
        ValueError: the arrays differ in length, or a confidence is outside [0, 1].
    """
    conf = np.asarray(confidence, dtype=np.float64).ravel()
    corr = np.asarray(correct, dtype=np.float64).ravel()
    if conf.shape != corr.shape:
        raise ValueError(f"{conf.size} confidences for {corr.size} correctness values")
    if conf.size and not (np.all(conf >= 0.0) and np.all(conf <= 1.0)):
        raise ValueError("confidences must lie in [0, 1] (pass each frame's top probability)")
    ids = np.searchsorted(np.linspace(0.0, 1.0, n_bins + 1)[1:-1], conf)
    return (
        np.bincount(ids, minlength=n_bins).astype(np.float64),
        np.bincount(ids, weights=conf, minlength=n_bins),
        np.bincount(ids, weights=corr, minlength=n_bins),
    )


@dataclass(frozen=True)
class Reliability:
    """The reliability diagram of a task's test frames (the module docstring).

    Attributes:
        edges: (B+1,) bin edges of the confidence, 0..1.
        count: (B,) frames per bin.
        confidence: (B,) mean top probability of the bin's frames (NaN: empty bin).
        accuracy: (B,) their mean correctness, 0..1 (NaN: empty bin).
        ece: expected calibration error, Σ_b (count_b / N) |accuracy_b − confidence_b|, 0..1.
    """

    edges: tuple[float, ...]
    count: tuple[int, ...]
    confidence: tuple[float, ...]
    accuracy: tuple[float, ...]
    ece: float

    @property
    def n_frames(self) -> int:
        """Frames over all bins."""
        return int(sum(self.count))

    @classmethod
    def of(cls, count: ArrayLike, confidence_sum: ArrayLike, correct_sum: ArrayLike) -> Reliability:
        """From (B,) sums of `reliability_sums`, or (N, B) ones of N reaches (summed here).

        Raises:
            ValueError: the three arrays differ in shape or hold no frame.
        """
        arrs = [np.asarray(a, dtype=np.float64) for a in (count, confidence_sum, correct_sum)]
        if len({a.shape for a in arrs}) != 1 or arrs[0].ndim == 0:
            shapes = ", ".join(str(a.shape) for a in arrs)
            raise ValueError(f"reliability sums of shapes {shapes}: pass three (B,) or (N, B)")
        n, conf, corr = (a.reshape(-1, a.shape[-1]).sum(axis=0) for a in arrs)
        total = float(n.sum())
        if total <= 0:
            raise ValueError("no frame in the reliability sums: score at least one reach")
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_conf, acc = conf / n, corr / n
        gap = np.where(n > 0, np.abs(acc - mean_conf), 0.0)
        return cls(
            edges=tuple(float(e) for e in np.linspace(0.0, 1.0, n.size + 1)),
            count=tuple(int(c) for c in np.rint(n)),
            confidence=tuple(float(v) for v in mean_conf),
            accuracy=tuple(float(v) for v in acc),
            ece=float((n * gap).sum() / total),
        )

    def as_dict(self) -> dict[str, Any]:
        """The ``reliability`` block of a record (empty bins become null when stored)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, block: Mapping[str, Any]) -> Reliability:
        """A record's ``reliability`` block back (null → NaN).

        Raises:
            ValueError: the block lacks a field or its bins differ in number.
        """
        missing = [k for k in ("edges", "count", "confidence", "accuracy", "ece") if k not in block]
        if missing:
            raise ValueError(f"reliability block lacks {', '.join(missing)}")

        def floats(key: str) -> tuple[float, ...]:
            return tuple(np.nan if v is None else float(v) for v in block[key])

        out = cls(
            floats("edges"),
            tuple(int(c) for c in block["count"]),
            floats("confidence"),
            floats("accuracy"),
            float(block["ece"]),
        )
        b = len(out.count)
        if len(out.edges) != b + 1 or len(out.confidence) != b or len(out.accuracy) != b:
            raise ValueError(f"reliability block with {b} counts but other lengths differ")
        return out
