"""The realism report's outputs: the Markdown tables, the figure and the JSON record
(`leaderboard.protocol.realism.RealismReport`)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from human_models.fileio import atomic_write, save_figure, to_jsonable
from human_models.stats import MeanCI
from leaderboard.protocol.realism import RealismReport

AXES = ("x", "y", "z")


def _ci(c: MeanCI, scale: float = 1.0, digits: int = 2) -> str:
    if not math.isfinite(c.mean):
        return "–"
    return f"{c.mean * scale:.{digits}f} [{c.lo * scale:.{digits}f}, {c.hi * scale:.{digits}f}]"


def _val(v: float, lo: float, hi: float, digits: int = 2) -> str:
    if not math.isfinite(v):
        return "–"
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return f"{v:.{digits}f}"
    return f"{v:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def _name(r: RealismReport) -> str:
    return f"{r.label} {r.layout}"


def _row(cells: Sequence[str]) -> str:
    return "| " + " | ".join(cells) + " |"


def kinematics_table(reports: Sequence[RealismReport]) -> str:
    """Markdown: people, reaches, duration, time of peak speed, straightness and end-point
    scatter (mean over targets [min, max]) of every dataset."""
    lines = [
        _row(
            [
                "data",
                "people",
                "reaches",
                "duration (s)",
                "peak speed (fraction)",
                "straightness",
                "end-point scatter (cm)",
            ]
        ),
        _row(["---"] + ["---:"] * 6),
    ]
    for r in reports:
        m = r.measures
        sc = m.endpoint_scatter_m[np.isfinite(m.endpoint_scatter_m)] * 100.0
        scatter = f"{sc.mean():.2f} [{sc.min():.2f}, {sc.max():.2f}]" if sc.size else "–"
        lines.append(
            _row(
                [
                    _name(r),
                    str(m.n_people),
                    str(m.n_reaches),
                    _ci(m.duration_s),
                    _ci(m.peak_time_frac),
                    _ci(m.straightness, digits=3),
                    scatter,
                ]
            )
        )
    return "\n".join(lines)


def start_table(reports: Sequence[RealismReport]) -> str:
    """Markdown: start-position SD (cm) within and between people, per axis, with intervals."""
    lines = [
        _row(["data", "start SD", *(f"{a} (cm)" for a in AXES)]),
        _row(["---"] * 2 + ["---:"] * 3),
    ]
    for r in reports:
        m = r.measures
        for kind, sd, ci in (
            ("within people", m.start_within_m, m.start_within_ci_m),
            ("between people", m.start_between_m, m.start_between_ci_m),
        ):
            cells = [_val(100 * sd[a], 100 * ci[0, a], 100 * ci[1, a]) for a in range(3)]
            lines.append(_row([_name(r), kind, *cells]))
    return "\n".join(lines)


def drop_table(reports: Sequence[RealismReport]) -> str:
    """Markdown: every predictor's early accuracy (%) on seen and unseen people, the drop
    (percentage points) and the time its folds took (s), per dataset."""
    lines = [
        _row(["predictor", "data", "seen (%)", "unseen (%)", "drop (points)", "time (s)"]),
        _row(["---", "---", "---:", "---:", "---:", "---:"]),
    ]
    names = list(dict.fromkeys(d.predictor for r in reports for d in r.drops))
    for name in names:
        for r in reports:
            for d in r.drops:
                if d.predictor != name:
                    continue
                if d.error:
                    lines.append(_row([name, _name(r), "failed", "failed", d.error[:80], "–"]))
                    continue
                lines.append(
                    _row(
                        [
                            name,
                            _name(r),
                            _ci(d.seen, digits=1),
                            _ci(d.unseen, digits=1),
                            _ci(d.drop, digits=1),
                            f"{d.seconds:.0f}",
                        ]
                    )
                )
    return "\n".join(lines)


def format_report(reports: Sequence[RealismReport]) -> str:
    """The three tables (Markdown), each under a heading."""
    parts = [
        "Kinematics (mean [95 % bootstrap interval over people])",
        kinematics_table(reports),
        "Start-position spread (SD [95 % interval, people resampled])",
        start_table(reports),
    ]
    if any(r.drops for r in reports):
        parts += [
            "Early accuracy (mean of 20/40/60/80 % of the reach), seen vs unseen people",
            drop_table(reports),
        ]
    return "\n\n".join(parts) + "\n"


def _box(ax, data: list[np.ndarray], labels: list[str], title: str, ylabel: str) -> None:
    ax.boxplot([d[np.isfinite(d)] for d in data], showfliers=False)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right", fontsize=8)
    ax.set_title(title, fontsize=10)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, axis="y")


def _start_panel(ax, reports: Sequence[RealismReport], labels: list[str]) -> None:
    width = 0.13
    colors = ("tab:blue", "tab:orange", "tab:green")
    x = np.arange(len(reports))
    for j, kind in enumerate(("within", "between")):
        for a in range(3):
            vals = [100 * getattr(r.measures, f"start_{kind}_m")[a] for r in reports]
            ci = np.array([100 * getattr(r.measures, f"start_{kind}_ci_m")[:, a] for r in reports])
            err = np.abs(np.nan_to_num(ci.T - np.array(vals)[None, :]))
            ax.bar(
                x + (3 * j + a - 2.5) * width,
                vals,
                width,
                yerr=err,
                capsize=2,
                color=colors[a],
                hatch="//" if j else None,
                edgecolor="k",
                linewidth=0.4,
                label=f"{kind} {AXES[a]}",
            )
    ax.set_xticks(x, labels, rotation=30, ha="right", fontsize=8)
    ax.set_title("start SD per axis (hatched: between people)", fontsize=10)
    ax.set_ylabel("cm")
    ax.legend(fontsize=6, ncol=2)
    ax.grid(alpha=0.3, axis="y")


def _drop_panel(ax, reports: Sequence[RealismReport], labels: list[str]) -> None:
    names = list(dict.fromkeys(d.predictor for r in reports for d in r.drops))
    if not names:
        ax.axis("off")
        return
    width = 0.8 / len(reports)
    x = np.arange(len(names))
    for i, r in enumerate(reports):
        by = {d.predictor: d.drop for d in r.drops}
        vals = np.array([by[n].mean if n in by else np.nan for n in names])
        lo = np.array([by[n].lo if n in by else np.nan for n in names])
        hi = np.array([by[n].hi if n in by else np.nan for n in names])
        err = np.abs(np.nan_to_num(np.vstack([vals - lo, hi - vals])))
        ax.bar(
            x + (i - (len(reports) - 1) / 2) * width,
            vals,
            width,
            yerr=err,
            capsize=2,
            label=labels[i],
        )
    ax.axhline(0.0, color="k", lw=0.6)
    ax.set_xticks(x, names, rotation=30, ha="right", fontsize=8)
    ax.set_title("early-accuracy drop, seen → unseen people", fontsize=10)
    ax.set_ylabel("percentage points")
    ax.legend(fontsize=6, ncol=3, loc="lower center")
    ax.grid(alpha=0.3, axis="y")


def plot_report(reports: Sequence[RealismReport], path: str | Path) -> Path:
    """Write the report's figure (PNG): duration, time of peak speed, straightness, start
    spread, end-point scatter and the predictors' drops, one box or bar per dataset."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = [_name(r) for r in reports]
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    per = [r.measures.per_reach for r in reports]
    _box(axes[0, 0], [p[:, 0] for p in per], labels, "movement duration", "s")
    _box(axes[0, 1], [p[:, 1] for p in per], labels, "time of peak speed", "fraction of reach")
    _box(axes[0, 2], [p[:, 2] for p in per], labels, "path straightness", "chord / path length")
    _start_panel(axes[1, 0], reports, labels)
    _box(
        axes[1, 1],
        [100 * r.measures.endpoint_scatter_m for r in reports],
        labels,
        "end-point scatter per target",
        "cm (RMS about the target's mean)",
    )
    _drop_panel(axes[1, 2], reports, labels)
    fig.suptitle("reach-envs: realism of the reaches (boxes: reaches or targets; bars: 95 % CI)")
    fig.tight_layout()
    path = save_figure(fig, path, dpi=100)
    plt.close(fig)
    return path


def write_report(
    reports: Sequence[RealismReport], out_dir: str | Path, figure: str | Path | None = None
) -> dict[str, Path]:
    """Write ``realism.md`` (the tables), ``realism.json`` (every number) and the figure
    (`figure`, default ``realism.png``) into `out_dir`; returns the paths by kind."""
    out = Path(out_dir)
    # arrays to nested lists first (keeping their shape), then floats rounded, NaN as null
    record = [to_jsonable(to_jsonable(dataclasses.asdict(r)), digits=6) for r in reports]
    return {
        "figure": plot_report(reports, out / "realism.png" if figure is None else figure),
        "table": atomic_write(out / "realism.md", format_report(reports)),
        "json": atomic_write(out / "realism.json", json.dumps(record, indent=1) + "\n"),
    }
