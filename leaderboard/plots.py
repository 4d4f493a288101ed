"""PNG plots of offline results (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from leaderboard.offline import OfflineResult, PerformanceSurface

Results = Mapping[str, OfflineResult] | Sequence[OfflineResult]


def _save(fig: Any, path: Path) -> Path:
    """Write `fig` as a PNG to `path` (its folder created) and close it."""
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _named(results: Results) -> dict[str, OfflineResult]:
    if isinstance(results, Mapping):
        return dict(results)
    return {r.predictor: r for r in results}


def plot_curves(
    results: Results, path: str | os.PathLike[str], *, by: str = "time", title: str = ""
) -> Path:
    """Accuracy over the fraction of the reach (`by` = ``time`` or ``distance``), one line per
    result, shaded ± 1 standard error over reaches. Writes a PNG and returns its path."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    for name, r in _named(results).items():
        arr = r.curve_time if by == "time" else r.curve_distance
        m = 100 * arr.mean(axis=0)
        se = 100 * arr.std(axis=0) / np.sqrt(max(len(arr), 1))
        ax.plot(100 * r.grid, m, label=name)
        ax.fill_between(100 * r.grid, m - se, m + se, alpha=0.2)
    what = "time" if by == "time" else "distance travelled"
    ax.set_xlabel(f"fraction of the reach by {what} [%]")
    ax.set_ylabel("correct classification [%]")
    ax.set_ylim(0, 101)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or f"accuracy over the reach ({what})")
    return _save(fig, path)


def plot_surface(
    surface: PerformanceSurface, path: str | os.PathLike[str], *, title: str = ""
) -> Path:
    """PFT's performance surface (Fig. 5a) as a heat map over (fraction of the reach, training
    reaches per class)."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(6, 4), dpi=120)
    im = ax.imshow(
        100 * surface.accuracy,
        aspect="auto",
        origin="lower",
        extent=(0, 100, surface.train_sizes[0] - 0.5, surface.train_sizes[-1] + 0.5),
        vmin=0,
        vmax=100,
        cmap="viridis",
    )
    fig.colorbar(im, ax=ax, label="correct classification [%]")
    ax.set_xlabel("fraction of the reach by time [%]")
    ax.set_ylabel("training reaches per class")
    ax.set_title(title or "performance surface (RRSV)")
    return _save(fig, path)


def plot_difference(
    a: OfflineResult, b: OfflineResult, path: str | os.PathLike[str], *, title: str = ""
) -> Path:
    """Accuracy of `a` minus `b` over the reach, in points (PFT Fig. 8)."""
    path = Path(path)
    fig, ax = plt.subplots(figsize=(6, 3.5), dpi=120)
    ax.plot(100 * a.grid, 100 * (a.curve("time") - b.curve("time")))
    ax.axhline(0, color="k", lw=0.8)
    ax.set_xlabel("fraction of the reach by time [%]")
    ax.set_ylabel(f"{a.predictor} − {b.predictor} [points]")
    ax.grid(alpha=0.3)
    ax.set_title(title or f"{a.predictor} over {b.predictor}")
    return _save(fig, path)


def plot_offline(results: Results, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``accuracy_time.png`` and ``accuracy_distance.png`` for `results` into `out_dir`."""
    out = Path(out_dir)
    return [
        plot_curves(results, out / "accuracy_time.png", by="time"),
        plot_curves(results, out / "accuracy_distance.png", by="distance"),
    ]
