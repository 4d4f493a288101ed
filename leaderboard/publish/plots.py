"""Plots of offline results (PNG files) and the board's figures (SVG text), matplotlib with the
Agg backend (no display needed).

Every board figure has a legend, and a row keeps one colour and marker in every figure
(`row_styles`: a fixed mapping by row name over 60 colours and 7 markers).
"""

from __future__ import annotations

import io
import math
import os
import re
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, TypeGuard

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from human_models.fileio import save_figure
from leaderboard.protocol.offline import OfflineResult
from leaderboard.protocol.surface import PerformanceSurface
from leaderboard.publish.board_tables import online_stats

Results = Mapping[str, OfflineResult] | Sequence[OfflineResult]


def _save(fig: Any, path: Path) -> Path:
    """Write `fig` as a PNG to `path` (its folder created) and close it."""
    fig.tight_layout()
    save_figure(fig, path)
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

#: markers cycled alongside the colours: (colour, marker) differs for the first 420 rows
MARKERS: tuple[str, ...] = ("o", "s", "^", "D", "v", "P", "X")
#: (colour, marker) of one board row
Style = tuple[tuple[float, float, float], str]
#: (legend label, task block, style) of one row in a task's figure
Row = tuple[str, Mapping[str, Any], Style]


def palette() -> list[tuple[float, float, float]]:
    """60 distinct colours: tab20's ten dark colours, its ten light ones, then tab20b and
    tab20c."""

    def colours(name: str) -> list[tuple[float, float, float]]:
        cmap = plt.get_cmap(name)
        assert isinstance(cmap, ListedColormap), f"{name} is a listed colour map"
        rgb = np.asarray(cmap.colors, dtype=float)[:, :3]
        return [(float(r), float(g), float(b)) for r, g, b in rgb]

    tab = colours("tab20")
    return tab[0::2] + tab[1::2] + colours("tab20b") + colours("tab20c")


def row_style(i: int) -> Style:
    """Colour and marker of style slot `i`."""
    colours = palette()
    return colours[i % len(colours)], MARKERS[i % len(MARKERS)]


def row_styles(names: Sequence[str], fixed: Sequence[str] = ()) -> dict[str, Style]:
    """A style per row name: the names of `fixed` (the built-in rows, in their order) keep their
    slot whether present or not, the other names follow in sorted order. Distinct colours for
    up to 60 rows, distinct (colour, marker) pairs for 420."""
    slots = {n: i for i, n in enumerate(dict.fromkeys(fixed))}
    for n in sorted(set(names) - set(slots)):
        slots[n] = len(slots)
    return {n: row_style(slots[n]) for n in dict.fromkeys(names)}


def _finite(x: Any) -> TypeGuard[float]:
    """`x` is a finite int or float (not a bool)."""
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _mean_err(block: Any, scale: float) -> tuple[float, list[float]] | None:
    """(mean, [below, above]) of a ``{"mean", "ci"}`` block times `scale` (None: no mean)."""
    if not isinstance(block, Mapping) or not _finite(block.get("mean")):
        return None
    m = float(block["mean"])
    ci = [*(block.get("ci") or []), None, None][:2]
    lo, hi = (float(x) if _finite(x) else m for x in ci)
    return scale * m, [scale * max(m - lo, 0.0), scale * max(hi - m, 0.0)]


def _draw_row(axes: Sequence[Any], b: Mapping[str, Any], style: Style) -> bool:
    """Draw one row's offline front and tuned point (left) and accuracy curve (right); True
    when it has an online point."""
    colour, marker = style
    fr = [
        p
        for p in b.get("front_offline") or []
        if _finite(p.get("decision_fraction")) and _finite(p.get("accuracy"))
    ]
    if fr:
        fr.sort(key=lambda p: p["decision_fraction"])
        axes[0].plot(
            [100 * p["decision_fraction"] for p in fr],
            [p["accuracy"] for p in fr],
            color=colour,
            lw=1.2,
            alpha=0.7,
        )
    st = online_stats(b)
    x, y = _mean_err(st.get("decision_fraction"), 100.0), _mean_err(st.get("correct"), 1.0)
    if x is not None and y is not None:
        axes[0].errorbar(
            x[0],
            y[0],
            xerr=[[x[1][0]], [x[1][1]]],
            yerr=[[y[1][0]], [y[1][1]]],
            fmt=marker,
            color=colour,
            mec="k",
            ms=7,
            capsize=2,
            elinewidth=1,
            zorder=3,
        )
    grid, curve = b.get("curve_grid") or [], b.get("curve_time") or []
    if grid and len(grid) == len(curve):
        axes[1].plot(
            [100 * g for g in grid],
            [v if _finite(v) else math.nan for v in curve],
            color=colour,
            lw=1.2,
        )
    return x is not None and y is not None


def _legend(fig: Figure, handles: list[Any], labels: list[str]) -> None:
    """The figure's legend, right of the axes, in as many columns as it needs."""
    fig.legend(
        handles,
        labels,
        loc="center left",
        bbox_to_anchor=(1.0, 0.5),
        fontsize=8,
        frameon=False,
        ncols=1 + len(labels) // 24,
    )


def commit_figure(task: str, rows: Sequence[Row]) -> tuple[Figure, list[str]]:
    """One task's figure: left, each row's online accuracy (correct %) against its decision
    time (% of the reach) at its tuned rule, with 95 % CI bars, over its offline front
    (``front_offline``, a line); right, its offline accuracy over the reach. Returns the
    figure and its legend labels (one per row; a row without an online point says so)."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [3, 2]})
    handles, labels = [], []
    for name, b, style in rows:
        has_point = _draw_row(axes, b, style)
        handles.append(Line2D([], [], color=style[0], marker=style[1], mec="k", lw=1.2))
        labels.append(name if has_point else f"{name} (no online commit)")
    axes[0].set(
        xlabel="decision time, % of the reach",
        ylabel="correct %",
        xlim=(-2, 102),
        ylim=(-2, 102),
        title=f"{task}: tuned commit rule (points) and offline front",
    )
    axes[1].set(
        xlabel="% of the reach (time)",
        ylabel="offline accuracy %",
        xlim=(0, 100),
        ylim=(-2, 102),
        title=f"{task}: accuracy over the reach",
    )
    for ax in axes:
        ax.grid(alpha=0.3)
    _legend(fig, handles, labels)
    fig.tight_layout()
    return fig, labels


def reliability_figure(task: str, rows: Sequence[Row]) -> tuple[Figure, list[str]]:
    """One task's reliability diagram: left, per row and confidence bin the accuracy of the top
    target against the mean confidence of the bin's frames (%; the diagonal is perfect
    calibration); right, the frames per bin. Rows are those whose block has a ``reliability``
    block (`leaderboard.protocol.reliability.Reliability`); legend labels carry each row's ECE."""
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), gridspec_kw={"width_ratios": [3, 2]})
    axes[0].plot([0, 100], [0, 100], color="0.5", ls="--", lw=1)
    handles: list[Any] = [Line2D([], [], color="0.5", ls="--", lw=1)]
    labels = ["perfect calibration"]
    for name, b, (colour, marker) in rows:
        rel = b.get("reliability") or {}
        count = [c if _finite(c) else 0 for c in rel.get("count") or []]
        conf, acc = rel.get("confidence") or [], rel.get("accuracy") or []
        edges = rel.get("edges") or []
        keep = [i for i, c in enumerate(count) if c > 0 and _finite(conf[i]) and _finite(acc[i])]
        axes[0].plot(
            [100 * conf[i] for i in keep],
            [100 * acc[i] for i in keep],
            color=colour,
            marker=marker,
            mec="k",
            ms=5,
            lw=1.2,
        )
        centres = [50 * (edges[i] + edges[i + 1]) for i in range(len(count))]
        axes[1].plot(
            centres,
            [c if c > 0 else math.nan for c in count],
            color=colour,
            marker=marker,
            mec="k",
            ms=4,
            lw=1,
        )
        handles.append(Line2D([], [], color=colour, marker=marker, mec="k", lw=1.2))
        ece = rel.get("ece")
        labels.append(f"{name} (ECE {ece:.3f})" if _finite(ece) else name)
    axes[0].set(
        xlabel="confidence (top probability), %",
        ylabel="accuracy of the top target %",
        xlim=(0, 100),
        ylim=(-2, 102),
        title=f"{task}: reliability diagram",
    )
    axes[1].set(
        xlabel="confidence bin, %",
        ylabel="test frames",
        xlim=(0, 100),
        yscale="log",
        title=f"{task}: frames per confidence bin",
    )
    for ax in axes:
        ax.grid(alpha=0.3)
    _legend(fig, handles, labels)
    fig.tight_layout()
    return fig, labels


def surface_figure(name: str, surf: Mapping[str, Any]) -> tuple[Figure, list[str]]:
    """A stored performance surface (a record's ``extras.performance_surface``) as a heat map
    with its 50 % and 80 % accuracy contours (the legend's entries, returned with the figure)."""
    fig, ax = plt.subplots(figsize=(6.5, 3.6))
    sizes, acc = surf["train_sizes"], np.asarray(surf["accuracy"], dtype=np.float64)
    extent = (0, 100, min(sizes) - 0.5, max(sizes) + 0.5)
    im = ax.imshow(
        acc, aspect="auto", origin="lower", vmin=0, vmax=100, extent=extent, cmap="viridis"
    )
    fig.colorbar(im, ax=ax, label="accuracy %")
    levels = [(50.0, "w", "--"), (80.0, "k", "-")]
    if acc.ndim == 2 and min(acc.shape) > 1:
        x = np.linspace(0, 100, acc.shape[1])
        for lvl, colour, ls in levels:
            if acc.min() < lvl < acc.max():
                ax.contour(x, sizes, acc, levels=[lvl], colors=colour, linestyles=ls)
    labels = [f"{lvl:.0f} % accuracy" for lvl, _, _ in levels]
    handles = [Line2D([], [], color=c, ls=ls) for _, c, ls in levels]
    ax.legend(handles, labels, fontsize=8, loc="lower right", facecolor="0.7")
    ax.set(
        xlabel="% of the reach",
        ylabel="training reaches per class",
        title=f"{name} performance surface ({surf.get('layout', '')})",
    )
    return fig, labels


_SVG_NUMBER = re.compile(r"-?\d+\.\d+")
#: path data, and x/y/width/height attributes given in user units (no unit suffix)
_SVG_COORDS = re.compile(r'(\sd=|\s(?:x|y|width|height)=)"([-\d. MLCQZz\n]*)"')


def _short(match: re.Match[str]) -> str:
    return f"{float(match.group(0)):.1f}".removesuffix(".0")


def compact_svg(svg: str) -> str:
    """`svg` made smaller without changing how it looks: coordinates of path data and of x,
    y, width and height attributes rounded to 0.1 pt (a tenth of a screen pixel at most), each
    style used more than once moved into a class of the SVG's own style sheet, indentation
    dropped. Texts are left as they are."""

    def coords(m: re.Match[str]) -> str:
        return f'{m.group(1)}"{_SVG_NUMBER.sub(_short, m.group(2)).replace(" " + chr(10), " ")}"'

    svg = _SVG_COORDS.sub(coords, svg)
    used = Counter(re.findall(r' style="([^"]*)"', svg))
    cls = {k: f"s{i}" for i, (k, n) in enumerate(used.most_common()) if n > 1}

    def klass(m: re.Match[str]) -> str:
        return f' class="{cls[m.group(1)]}"' if m.group(1) in cls else m.group(0)

    svg = re.sub(r' style="([^"]*)"', klass, svg)
    sheet = "".join(f".{c}{{{k}}}" for k, c in cls.items())
    svg = svg.replace("</style>", sheet + "</style>", 1)
    return re.sub(r"\n[ \t]+", "\n", svg)


def svg_text(fig: Figure) -> str:
    """`fig` as SVG text (text kept as text, coordinates rounded by `compact_svg`, no date,
    stable ids: the same figure gives the same bytes); closes it."""
    buf = io.StringIO()
    with plt.rc_context(
        {
            "svg.fonttype": "none",
            "svg.hashsalt": "reach-envs-board",
            "font.sans-serif": ["DejaVu Sans"],
        }
    ):
        fig.savefig(buf, format="svg", bbox_inches="tight", metadata={"Date": None})
    plt.close(fig)
    return compact_svg(buf.getvalue())
