"""Offline evaluation of a predictor on recorded/synthesized reaches (the papers' protocol).

`evaluate_offline` streams every test reach frame by frame (`baselines.base.frames_of`), never
passing the label (the `oracle` bound excepted, through its documented `set_label` hook), and
returns an `OfflineResult` with per-reach arrays (so the leaderboard can bootstrap) and the
papers' metrics (PFT, Pérez-D'Arpino & Shah 2015, Sec. V-D):

- M1: % of reaches correctly classified at the last frame;
- M2: % of the frames at which the classification is correct, averaged over reaches;
- M3: milliseconds per `update` (mean, median, p99);
- M4: % of reaches correct at 20/40/60/80 % of the reach (by time);
- the accuracy curve over the fraction of the reach by time (PFT, HINT) and by distance
  travelled (MEDIRL Sec. V: "the ratio of the distance traversed by the hand to the total
  distance between the start and the target"; here the straight-line displacement from the first
  valid hand position, running maximum, over the distance from it to the last valid one — robust to
  sensor jitter, which inflates a path length);
- calibration: mean negative log-likelihood of the true target and Brier score, over frames,
  and the reliability data of every frame (the top probability, binned into `RELIABILITY_BINS`
  equal bins of [0, 1] as sklearn's ``calibration_curve(strategy="uniform")`` bins it, with the
  tie-aware correctness of the top target): per reach and bin the frame count and the sums of
  confidence and correctness, so reaches pool exactly (`leaderboard.protocol.reliability`).

"Correct" is tie-aware: a frame whose top probability is shared by n targets including the true
one counts 1/n (the expected accuracy of breaking ties at random), so the uniform belief scores
exactly 1/K.

`performance_surface` is PFT's repeated random sub-sampling validation (RRSV, Sec. V-A): for each
training-set size, `n_libraries` random libraries, each tested on `n_test_per_class` random
held-out reaches per motion class.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from baselines.base import Belief, Predictor, frames_of
from human_models import Layout, ReachDataset, ReachTrajectory
from leaderboard.protocol.reliability import RELIABILITY_BINS, Reliability, reliability_sums

#: fractions of the reach of M4 (PFT Table I uses 20/43/60/80; Sec. V-D defines M4 generally)
M4_FRACTIONS: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8)
#: the grid of the accuracy curves (fraction of the reach, 0..1)
CURVE_GRID: np.ndarray = np.linspace(0.0, 1.0, 101)

PriorSource = (
    Sequence[np.ndarray | None] | Callable[[int, ReachTrajectory], np.ndarray | None] | None
)


class PredictorError(RuntimeError):
    """A predictor broke the contract during evaluation (the message names it and the problem).

    Attributes:
        cause: where: ``reset``, ``update`` (it raised) or ``invalid_belief`` (it returned no
            `Belief`, or one that breaks the contract); a `leaderboard.trust.failures` cause.
    """

    def __init__(self, message: str, cause: str) -> None:
        super().__init__(message)
        self.cause = cause


@dataclass
class OfflineResult:
    """Per-reach results of `evaluate_offline` (N reaches, G = len(grid)).

    Attributes:
        predictor: registry name (or class name) of the predictor.
        layout: layout name.
        targets: (N,) true targets.
        classes: (N,) motion classes.
        duration_s: (N,) reach durations.
        final_correct: (N,) correctness at the last frame (0..1, tie-aware).
        time_correct: (N,) fraction of frames correct.
        curve_time: (N, G) correctness at each fraction of the reach by time: the belief after
            the last frame whose time fraction is <= the grid value.
        curve_distance: (N, G) correctness by distance travelled: the belief at the first frame
            whose progress reaches the grid value (the last frame if never reached).
        nll: (N,) mean over frames of −log p(true target) (probabilities floored at 1e-12).
        brier: (N,) mean over frames of Σ_k (p_k − 1[k = target])².
        update_ms: (U,) every `update` latency in milliseconds.
        grid: (G,) the curve grid.
        meta: free-form provenance (config, pass_start, priors...).
        rel_count: (N, B) frames whose top probability falls in each reliability bin
            (`leaderboard.protocol.reliability.reliability_sums`; None when not computed).
        rel_confidence: (N, B) sum of those frames' top probabilities.
        rel_correct: (N, B) sum of their tie-aware correctness.
    """

    predictor: str
    layout: str
    targets: np.ndarray
    classes: np.ndarray
    duration_s: np.ndarray
    final_correct: np.ndarray
    time_correct: np.ndarray
    curve_time: np.ndarray
    curve_distance: np.ndarray
    nll: np.ndarray
    brier: np.ndarray
    update_ms: np.ndarray
    grid: np.ndarray = field(default_factory=lambda: CURVE_GRID.copy())
    meta: dict[str, Any] = field(default_factory=dict)
    rel_count: np.ndarray | None = None
    rel_confidence: np.ndarray | None = None
    rel_correct: np.ndarray | None = None

    @property
    def n_reaches(self) -> int:
        return int(self.targets.size)

    def __repr__(self) -> str:
        """Two lines: the headline scores, then the shape of every array (not its values)."""
        head = f"OfflineResult({self.predictor!r} on {self.layout!r}: {self.n_reaches} reaches"
        if self.n_reaches and self.update_ms.size:
            m4 = "/".join(f"{v:.0f}" for v in self.m4.values())
            head += (
                f", M1 {self.m1:.1f} %, M2 {self.m2:.1f} %, M4 {m4} % at 20/40/60/80 %, "
                f"NLL {float(self.nll.mean()):.3f}, Brier {float(self.brier.mean()):.3f}, "
                f"update median {self.m3['median']:.3g} ms"
            )
        shapes = ", ".join(f"{k} {v.shape}" for k, v in self.arrays().items())
        return f"{head};\n  arrays: {shapes})"

    @property
    def m1(self) -> float:
        """% of reaches correct at the end."""
        return 100.0 * float(self.final_correct.mean())

    @property
    def m2(self) -> float:
        """% of the time correct, averaged over reaches."""
        return 100.0 * float(self.time_correct.mean())

    @property
    def m3(self) -> dict[str, float]:
        """ms per update: mean, median, p99."""
        u = self.update_ms
        return {
            "mean": float(u.mean()),
            "median": float(np.median(u)),
            "p99": float(np.percentile(u, 99)),
        }

    def accuracy_at(self, fractions: Iterable[float], by: str = "time") -> np.ndarray:
        """% of reaches correct at each fraction of the reach (`by` = ``time`` or
        ``distance``), read off the curve grid (linear interpolation)."""
        curve = self.curve(by)
        return np.array([100.0 * float(np.interp(f, self.grid, curve)) for f in fractions])

    def curve(self, by: str = "time") -> np.ndarray:
        """(G,) mean correctness over reaches at each grid fraction."""
        if by not in ("time", "distance"):
            raise ValueError(f"by must be 'time' or 'distance', got {by!r}")
        arr = self.curve_time if by == "time" else self.curve_distance
        return arr.mean(axis=0)

    @property
    def m4(self) -> dict[float, float]:
        """% correct at 20/40/60/80 % of the reach (by time)."""
        return dict(zip(M4_FRACTIONS, self.accuracy_at(M4_FRACTIONS), strict=True))

    def reliability(self) -> Reliability | None:
        """The reliability diagram and ECE of every frame of every reach (None: not computed
        or no frame)."""
        count, conf, correct = self.rel_count, self.rel_confidence, self.rel_correct
        if count is None or conf is None or correct is None or count.sum() <= 0:
            return None
        return Reliability.of(count, conf, correct)

    def summary(self) -> dict[str, Any]:
        """The headline numbers as plain floats."""
        return {
            "predictor": self.predictor,
            "layout": self.layout,
            "n_reaches": self.n_reaches,
            "M1": self.m1,
            "M2": self.m2,
            "M3_ms": self.m3,
            "M4": {f"{int(100 * f)}%": v for f, v in self.m4.items()},
            "nll": float(self.nll.mean()),
            "brier": float(self.brier.mean()),
        }

    def arrays(self) -> dict[str, np.ndarray]:
        """Per-reach arrays by name (for storage and bootstrapping); the reliability sums
        when computed."""
        return {
            name: getattr(self, name)
            for name in (
                "targets",
                "classes",
                "duration_s",
                "final_correct",
                "time_correct",
                "curve_time",
                "curve_distance",
                "nll",
                "brier",
                "update_ms",
                "grid",
                "rel_count",
                "rel_confidence",
                "rel_correct",
            )
            if getattr(self, name) is not None
        }

    @staticmethod
    def concatenate(results: Sequence[OfflineResult]) -> OfflineResult:
        """One result holding the reaches of several (e.g. the random libraries of RRSV)."""
        if not results:
            raise ValueError("nothing to concatenate")
        first = results[0]
        keys = set.intersection(*(set(r.arrays()) for r in results))
        cat = {k: np.concatenate([r.arrays()[k] for r in results]) for k in keys}
        cat["grid"] = first.grid
        return OfflineResult(
            predictor=first.predictor, layout=first.layout, meta=dict(first.meta), **cat
        )


def tie_correct(p: np.ndarray, target: int) -> float:
    """Tie-aware correctness of one belief `p` (K,) for the true `target`: 1/n when the top
    probability is shared by n targets including it, else 0."""
    top = p.max()
    ties = p >= top - 1e-12 * max(1.0, top)
    return float(ties[target]) / float(ties.sum())


def _progress(hand: np.ndarray) -> np.ndarray:
    """(T,) fraction of the start→end distance covered (module docstring), NaN frames carry the
    previous value."""
    ok = np.all(np.isfinite(hand), axis=1)
    out = np.zeros(len(hand))
    if ok.sum() < 2:
        return out
    valid = hand[ok]
    total = np.linalg.norm(valid[-1] - valid[0])
    if total <= 0:
        return out
    d = np.full(len(hand), np.nan)
    d[ok] = np.linalg.norm(valid - valid[0], axis=1) / total
    d = np.where(np.isnan(d), -np.inf, d)
    return np.clip(np.maximum.accumulate(d), 0.0, 1.0)


def _prior_for(priors: PriorSource, i: int, traj: ReachTrajectory) -> np.ndarray | None:
    if priors is None:
        return None
    if callable(priors):
        return priors(i, traj)
    return priors[i]


#: the per-reach arrays `_score` fills
_PER_REACH: tuple[str, ...] = (
    "final_correct",
    "time_correct",
    "curve_time",
    "curve_distance",
    "nll",
    "brier",
    "duration_s",
    "rel_count",
    "rel_confidence",
    "rel_correct",
)


def _pname(predictor: Predictor) -> str:
    return predictor.name or type(predictor).__name__


def _stream(
    predictor: Predictor,
    layout: Layout,
    traj: ReachTrajectory,
    i: int,
    start: int | None,
    prior: np.ndarray | None,
) -> tuple[np.ndarray, np.ndarray]:
    """Reset `predictor` for reach `i` (the oracle also gets the label) and stream its frames:
    (T, K) probabilities and (T,) update latencies in ms. A contract break is a
    `PredictorError` naming the predictor, the reach and the frame."""
    name, k = _pname(predictor), layout.n_targets
    try:
        predictor.reset(layout, start=start, prior=prior)
        if getattr(predictor, "uses_label", False):
            predictor.set_label(traj.target)
    except Exception as exc:
        msg = f"predictor {name!r} failed in reset() for reach {i}: {exc!r}"
        raise PredictorError(msg, "reset") from exc
    frames = frames_of(traj)
    probs = np.empty((len(frames), k))
    lat = np.empty(len(frames))
    for j, fr in enumerate(frames):
        t0 = time.perf_counter()
        try:
            belief = predictor.update(fr)
        except Exception as exc:
            msg = f"predictor {name!r} raised in update() on reach {i}, frame {j}: {exc!r}"
            raise PredictorError(msg, "update") from exc
        lat[j] = (time.perf_counter() - t0) * 1e3
        if not isinstance(belief, Belief):
            msg = (
                f"predictor {name!r} returned {type(belief).__name__} from update() on reach "
                f"{i}, frame {j}; it must return a baselines.Belief"
            )
            raise PredictorError(msg, "invalid_belief")
        try:
            belief.validate(k)
        except ValueError as exc:
            msg = f"predictor {name!r}, reach {i}, frame {j}: {exc}"
            raise PredictorError(msg, "invalid_belief") from None
        probs[j] = belief.probs
    return probs, lat


def _score(probs: np.ndarray, traj: ReachTrajectory, grid: np.ndarray) -> dict[str, Any]:
    """The per-reach metrics of `OfflineResult` for one reach's (T, K) beliefs."""
    tgt = traj.target
    correct = np.array([tie_correct(p, tgt) for p in probs])
    t = traj.t - traj.t[0]
    tfrac = t / t[-1] if t[-1] > 0 else np.ones_like(t)
    idx_t = np.clip(np.searchsorted(tfrac, grid, side="right") - 1, 0, len(t) - 1)
    prog = _progress(traj.hand)
    idx_d = np.minimum(np.searchsorted(prog, grid - 1e-12, side="left"), len(t) - 1)
    onehot = np.zeros(probs.shape[1])
    onehot[tgt] = 1.0
    rel_count, rel_confidence, rel_correct = reliability_sums(probs.max(axis=1), correct)
    return {
        "rel_count": rel_count,
        "rel_confidence": rel_confidence,
        "rel_correct": rel_correct,
        "final_correct": correct[-1],
        "time_correct": correct.mean(),
        "curve_time": correct[idx_t],
        "curve_distance": correct[idx_d],
        "nll": float(-np.log(np.maximum(probs[:, tgt], 1e-12)).mean()),
        "brier": float(((probs - onehot) ** 2).sum(axis=1).mean()),
        "duration_s": traj.duration_s,
    }


def evaluate_offline(
    predictor: Predictor,
    test_dataset: ReachDataset,
    *,
    priors: PriorSource = None,
    pass_start: bool = True,
    progress: bool = False,
    grid: np.ndarray | None = None,
) -> OfflineResult:
    """Stream every reach of `test_dataset` through a fitted `predictor`.

    Args:
        predictor: fitted predictor (its `fit` is not called here).
        test_dataset: the test reaches; their labels are used for scoring only.
        priors: task-level prior per reach — a sequence (one (K,) array or None per reach) or a
            callable ``(index, trajectory) -> (K,) | None`` — passed to ``reset(prior=...)``.
        pass_start: pass each reach's start index to ``reset`` (PFT's motion classes are
            start × target); free starts (-1) are passed as None.
        progress: show a tqdm progress bar.
        grid: fractions of the reach for the curves (default `CURVE_GRID`).

    Raises:
        PredictorError: the predictor raised, or returned a belief that breaks the contract
            (wrong length, NaN, negative or unnormalized probabilities); the message names the
            predictor, the reach and the frame.
    """
    grid = CURVE_GRID.copy() if grid is None else np.asarray(grid, dtype=np.float64)
    layout = test_dataset.layout
    name = _pname(predictor)
    if priors is not None and not callable(priors) and len(priors) != len(test_dataset):
        raise ValueError(f"{len(priors)} priors for {len(test_dataset)} test reaches")
    n = len(test_dataset)
    iterator: Iterable[tuple[int, ReachTrajectory]] = enumerate(test_dataset)
    if progress:
        from tqdm import tqdm

        iterator = tqdm(iterator, total=n, desc=f"evaluate {name}")
    beliefs, latencies = [], []
    for i, traj in iterator:
        start = traj.start if (pass_start and traj.start >= 0) else None
        probs, lat = _stream(predictor, layout, traj, i, start, _prior_for(priors, i, traj))
        beliefs.append(probs)
        latencies.append(lat)
    meta = {
        "config": getattr(predictor, "config", None) and predictor.config.to_dict(),
        "pass_start": pass_start,
        "priors": priors is not None,
    }
    return score_beliefs(name, beliefs, latencies, test_dataset, meta=meta, grid=grid)


def score_beliefs(
    name: str,
    beliefs: Sequence[np.ndarray],
    latency_ms: Sequence[np.ndarray],
    test_dataset: ReachDataset,
    *,
    meta: dict[str, Any],
    grid: np.ndarray | None = None,
) -> OfflineResult:
    """The `OfflineResult` of beliefs already streamed: per reach of `test_dataset` its (T, K)
    probabilities and (T,) update latencies (ms); `meta` as `evaluate_offline` records it."""
    grid = CURVE_GRID.copy() if grid is None else np.asarray(grid, dtype=np.float64)
    n = len(test_dataset)
    rows = [_score(p, traj, grid) for p, traj in zip(beliefs, test_dataset, strict=True)]
    shapes = {"curve_time": (n, grid.size), "curve_distance": (n, grid.size)}
    shapes.update({k: (n, RELIABILITY_BINS) for k in _PER_REACH if k.startswith("rel_")})
    out = {
        k: np.array([r[k] for r in rows], dtype=np.float64).reshape(shapes.get(k, (n,)))
        for k in _PER_REACH
    }
    return OfflineResult(
        predictor=name,
        layout=test_dataset.layout.name,
        targets=test_dataset.targets,
        classes=test_dataset.motion_classes(),
        update_ms=np.concatenate(latency_ms) if len(latency_ms) else np.zeros(0),
        grid=grid,
        meta=meta,
        **out,
    )
