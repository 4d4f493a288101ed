"""PFT's performance surface on a suite (an extra of the board's PFT row)."""

from __future__ import annotations

from typing import Any

from human_models.fileio import to_jsonable
from leaderboard.suites import Suite

#: training reaches per class and random libraries of the surface, per suite
_QUICK_SIZES, _QUICK_LIBRARIES = (2, 3, 4, 5, 6), 3
_STANDARD_SIZES, _STANDARD_LIBRARIES = (4, 6, 8, 10, 12, 14), 5


def pft_surface(suite: Suite, *, pft_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """PFT's performance surface (Pérez-D'Arpino & Shah 2015, Fig. 5a) on the suite's
    ``sort_bins`` data: accuracy (%) over (training reaches per class, fraction of the reach) by
    repeated random sub-sampling (`leaderboard.offline.performance_surface`), rounded to 3
    decimals for the record. The built-in PFT is trusted code and runs in this process. Quick:
    sizes 2–6, 3 libraries; standard: 4–14, 5."""
    from baselines.registry import make
    from human_models.synthesis import synthesize
    from leaderboard.offline import performance_surface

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
