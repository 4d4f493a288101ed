"""PFT's performance surface (`performance_surface`) and its run on a suite (an extra of the
board's PFT row, `pft_surface`)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.base import Predictor
from human_models import ReachDataset
from human_models.fileio import to_jsonable
from leaderboard.protocol.offline import OfflineResult, evaluate_offline
from leaderboard.protocol.suites import Suite

#: training reaches per class and random libraries of the surface, per suite
_QUICK_SIZES, _QUICK_LIBRARIES = (2, 3, 4, 5, 6), 3
_STANDARD_SIZES, _STANDARD_LIBRARIES = (4, 6, 8, 10, 12, 14), 5


def pft_surface(suite: Suite, *, pft_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """PFT's performance surface (Pérez-D'Arpino & Shah 2015, Fig. 5a) on the suite's
    ``sort_bins`` data: accuracy (%) over (training reaches per class, fraction of the reach) by
    repeated random sub-sampling (`performance_surface`), rounded to 3
    decimals for the record. The built-in PFT is trusted code and runs in this process. Quick:
    sizes 2–6, 3 libraries; standard: 4–14, 5."""
    from baselines.registry import make
    from human_models.synthesis import synthesize

    quick = suite.name == "quick"
    sizes = _QUICK_SIZES if quick else _STANDARD_SIZES
    n_lib = _QUICK_LIBRARIES if quick else _STANDARD_LIBRARIES
    task = next(t for t in suite.tasks if t.layout == "sort_bins")
    ds = synthesize("sort_bins", max(sizes) + 2, task.subjects, task.sensor, task.seeds[0])
    opts = pft_options or {}
    surf = performance_surface(
        lambda: make("pft", **opts), ds, sizes, n_libraries=n_lib, n_test_per_class=2
    )
    record = {
        "layout": "sort_bins",
        "sensor": task.sensor,
        "train_sizes": list(sizes),
        "n_libraries": n_lib,
        "grid": surf.grid[::5],
        "accuracy": [list(100.0 * row[::5]) for row in surf.accuracy],
    }
    return to_jsonable(record, digits=3)


@dataclass
class PerformanceSurface:
    """PFT's performance surface (Fig. 5a): accuracy over (training-set size, fraction of the
    reach).

    Attributes:
        train_sizes: (S,) training reaches per motion class.
        grid: (G,) fractions of the reach (by time).
        accuracy: (S, G) mean correctness over all libraries and test reaches.
        per_library: (S, n_libraries, G) mean correctness of each random library.
        results: per size, the concatenated `OfflineResult` of all its libraries.
    """

    train_sizes: np.ndarray
    grid: np.ndarray
    accuracy: np.ndarray
    per_library: np.ndarray
    results: list[OfflineResult]

    def sem(self) -> np.ndarray:
        """(S, G) standard error of the mean over libraries."""
        n = self.per_library.shape[1]
        return (
            self.per_library.std(axis=1, ddof=1) / np.sqrt(n)
            if n > 1
            else np.zeros_like(self.accuracy)
        )

    def at(self, fraction: float) -> np.ndarray:
        """(S,) % accuracy at a fraction of the reach (Fig. 5b's slice at one third)."""
        return np.array([100 * np.interp(fraction, self.grid, row) for row in self.accuracy])


def performance_surface(
    make_predictor: Callable[[], Predictor],
    dataset: ReachDataset,
    train_sizes: Iterable[int] = range(4, 15),
    n_libraries: int = 25,
    n_test_per_class: int = 5,
    seed: int = 0,
    *,
    pass_start: bool = True,
    progress: bool = False,
) -> PerformanceSurface:
    """Repeated random sub-sampling validation (PFT Sec. V-A: 25 random libraries per size 4–14,
    five random test reaches per class, 125 tests per class).

    Library ``l`` of size ``n`` uses ``dataset.split("random", n_train_per_class=n,
    seed=seed + 1000 * n + l)``; its test reaches are `n_test_per_class` per motion class drawn
    from the held-out ones with the same seed.
    """
    sizes = np.array(list(train_sizes), dtype=np.int64)
    per_lib = []
    results = []
    for n in sizes:
        rows, res_n = [], []
        for lib in range(n_libraries):
            s = int(seed + 1000 * int(n) + lib)
            train, test = dataset.split("random", n_train_per_class=int(n), seed=s)
            rng = np.random.default_rng(s)
            classes = test.motion_classes()
            pick = []
            for c in np.unique(classes):
                idx = np.flatnonzero(classes == c)
                pick.extend(rng.permutation(idx)[:n_test_per_class].tolist())
            test = test.subset(sorted(pick))
            pred = make_predictor().fit(train)
            res = evaluate_offline(pred, test, pass_start=pass_start)
            rows.append(res.curve_time.mean(axis=0))
            res_n.append(res)
            if progress:
                acc3 = 100 * np.interp(1 / 3, res.grid, rows[-1])
                print(f"  size {n} library {lib}: acc@1/3 {acc3:.1f} %")
        per_lib.append(rows)
        results.append(OfflineResult.concatenate(res_n))
    per_library = np.array(per_lib)
    return PerformanceSurface(
        train_sizes=sizes,
        grid=results[0].grid,
        accuracy=per_library.mean(axis=1),
        per_library=per_library,
        results=results,
    )
