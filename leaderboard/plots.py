"""PNG plots of offline results and the board's figures (matplotlib, Agg backend: no display
needed)."""

from __future__ import annotations

import base64
import io
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from leaderboard.board_tables import online_stats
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


# -- the board's figures --------------------------------------------------------------------------

#: markers cycled with the 20 colours of tab20: (colour, marker) differs for the first 140 rows
MARKERS: tuple[str, ...] = ("o", "s", "^", "D", "v", "P", "X")


def row_style(i: int) -> tuple[tuple[float, ...], str]:
    """Colour and marker of the board's i-th row: tab20's ten dark colours, then its ten
    light ones, with `MARKERS` cycled alongside."""
    tab = list(plt.get_cmap("tab20").colors)
    colours = tab[0::2] + tab[1::2]
    return tuple(colours[i % len(colours)]), MARKERS[i % len(MARKERS)]


def _finite(x: Any) -> bool:
    return isinstance(x, int | float) and math.isfinite(x)


def _mean_err(block: Any, scale: float) -> tuple[float, list[float]] | None:
    """(mean, [below, above]) of a ``{"mean", "ci"}`` block times `scale` (None: no mean)."""
    if not isinstance(block, Mapping) or not _finite(block.get("mean")):
        return None
    m = float(block["mean"])
    lo, hi = [*(block.get("ci") or []), None, None][:2]
    lo, hi = (lo if _finite(lo) else m), (hi if _finite(hi) else m)
    return scale * m, [scale * max(m - lo, 0.0), scale * max(hi - m, 0.0)]


def _draw_row(axes: Sequence[Any], b: Mapping[str, Any], i: int) -> bool:
    """Draw one row's offline front and tuned point (left) and accuracy curve (right); True
    when it has an online point."""
    colour, marker = row_style(i)
    fr = [p for p in b.get("front_offline") or []
          if _finite(p.get("decision_fraction")) and _finite(p.get("accuracy"))]  # fmt: skip
    if fr:
        fr.sort(key=lambda p: p["decision_fraction"])
        axes[0].plot([100 * p["decision_fraction"] for p in fr], [p["accuracy"] for p in fr],
                     color=colour, lw=1.2, alpha=0.7, marker=".", ms=3)  # fmt: skip
    st = online_stats(b)
    x, y = _mean_err(st.get("decision_fraction"), 100.0), _mean_err(st.get("correct"), 1.0)
    if x is not None and y is not None:
        axes[0].errorbar(x[0], y[0], xerr=[[x[1][0]], [x[1][1]]], yerr=[[y[1][0]], [y[1][1]]],
                         fmt=marker, color=colour, mec="k", ms=7, capsize=2, elinewidth=1,
                         zorder=3)  # fmt: skip
    grid, curve = b.get("curve_grid") or [], b.get("curve_time") or []
    if grid and len(grid) == len(curve):
        axes[1].plot([100 * g for g in grid], [v if _finite(v) else math.nan for v in curve],
                     color=colour, lw=1.2)  # fmt: skip
    return x is not None and y is not None


def commit_figure(
    task: str, rows: Sequence[tuple[str, Mapping[str, Any], int]]
) -> tuple[Figure, list[str]]:
    """One task's figure: left, each row's online accuracy (correct %) against its decision
    time (% of the reach) at its tuned rule, with 95 % CI bars, over its offline front
    (``front_offline``, a line); right, its offline accuracy over the reach. `rows` are
    (label, task block, style index `row_style`). Returns the figure and its legend labels
    (one per row; a row without an online point says so)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [3, 2]})
    handles, labels = [], []
    for name, b, i in rows:
        has_point = _draw_row(axes, b, i)
        colour, marker = row_style(i)
        handles.append(Line2D([], [], color=colour, marker=marker, mec="k", lw=1.2))
        labels.append(name if has_point else f"{name} (no online commit)")
    axes[0].set(
        xlabel="decision time, % of the reach",
        ylabel="correct %",
        xlim=(-2, 102),
        ylim=(-2, 102),
        title=f"{task}: tuned commit rule (points) and offline front",
    )
    axes[1].set(xlabel="% of the reach (time)", ylabel="offline accuracy %", xlim=(0, 100),
                ylim=(-2, 102), title=f"{task}: accuracy over the reach")  # fmt: skip
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.legend(handles, labels, loc="center left", bbox_to_anchor=(1.0, 0.5), fontsize=8,
               frameon=False)  # fmt: skip
    fig.tight_layout()
    return fig, labels


def surface_figure(name: str, surf: Mapping[str, Any]) -> Figure:
    """A stored performance surface (a record's ``extras.performance_surface``) as a heat map."""
    fig, ax = plt.subplots(figsize=(5, 3.6))
    sizes = surf["train_sizes"]
    im = ax.imshow(surf["accuracy"], aspect="auto", origin="lower", vmin=0, vmax=100,
                   extent=(0, 100, min(sizes) - 0.5, max(sizes) + 0.5), cmap="viridis")  # fmt: skip
    fig.colorbar(im, ax=ax, label="accuracy %")
    ax.set(xlabel="% of the reach", ylabel="training reaches per class",
           title=f"{name} performance surface ({surf.get('layout', '')})")  # fmt: skip
    return fig


def png_base64(fig: Figure, dpi: int = 80) -> str:
    """`fig` as a base64 PNG (for embedding in HTML); closes it."""
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")
