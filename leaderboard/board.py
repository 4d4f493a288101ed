"""Render the board: ``LEADERBOARD.md`` and ``index.html`` (by default in the leaderboard's home,
`leaderboard.store.default_home`; the committed board is ``docs/board/``).

Results are grouped by suite (name, version, content hash): scores of different suite versions
are never mixed in one table. Within a group the newest result of each row (display name and
factory target) is shown; a submission's record under a built-in's name is left off
(`admissible`). Every row says how far it can be trusted (the overall table's ``provenance``):
sealed (hidden test sets) or "public seeds, self-reported", its signature (`leaderboard.store`;
a row that is not signed is marked in every table) and a missing network isolation. Each group
has an overall table (rank by the mean primary score, with its 95 % CI) and one table per task
(primary score with CI, M1, M2, M4, calibration, latency with the 120 Hz flag, the online
operating point). The HTML page adds PNG plots embedded as base64: accuracy over the reach per
task, the accuracy–decision-time fronts and PFT's performance surface (when a PFT result carries
one). Unreadable or foreign files in the store are skipped with a warning, listed at the bottom.
"""

from __future__ import annotations

import base64
import html
import io
import math
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

from human_models.fileio import atomic_write
from leaderboard.store import SIGNED, default_home, load_results


def _f(x: Any, nd: int = 1) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "–"
    return f"{x:.{nd}f}"


def _ci(block: dict[str, Any] | None, nd: int = 1) -> str:
    if not block:
        return "–"
    lo, hi = (block.get("ci") or [None, None])[:2]
    if lo is None or hi is None:
        return _f(block.get("mean"), nd)
    return f"{_f(block.get('mean'), nd)} [{_f(lo, nd)}, {_f(hi, nd)}]"


def _label(rec: dict[str, Any]) -> str:
    ref = (rec.get("predictor") or {}).get("reference")
    label = f"{rec['name']} *({ref})*" if ref else str(rec["name"])
    sig = rec.get("_signature", SIGNED)
    return label if sig == SIGNED else f"{label} ⚠ {sig}"


def provenance(rec: dict[str, Any]) -> str:
    """How far a row can be trusted: sealed or public seeds, its signature, network isolation."""
    fp = str(rec.get("secret_sha256") or "")
    parts = [f"sealed (secret {fp[:8]})" if rec.get("sealed") else "public seeds, self-reported"]
    parts.append(str(rec.get("_signature", SIGNED)))
    if not (rec.get("isolation") or {}).get("netns"):
        parts.append("no network isolation")
    return "; ".join(parts)


def admissible(records: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[str]]:
    """The records the board may show, and one note per record left off: a submission under a
    built-in's name (`leaderboard.entries.reserved_names`), or a built-in row whose factory is
    not a built-in."""
    from leaderboard.entries import name_key, reserved_names

    reserved = reserved_names()
    keep, notes = [], []
    for rec in records:
        pred = rec.get("predictor") or {}
        builtin = str(pred.get("target", "")).startswith("builtin:")
        if (pred.get("kind") == "builtin") != builtin or (
            not builtin and name_key(str(rec["name"])) in reserved
        ):
            notes.append(
                f"left off {rec.get('_file', rec['name'])}: the name {rec['name']!r} is reserved "
                f"for the built-in predictor, not {pred.get('target')!r}"
            )
        else:
            keep.append(rec)
    return keep, notes


def _row_key(rec: dict[str, Any]) -> tuple[str, str]:
    return str(rec["name"]), str((rec.get("predictor") or {}).get("target", ""))


def group_results(records: list[dict[str, Any]]) -> dict[tuple[str, str, str], list[dict]]:
    """(suite, version, hash) -> newest result per row (name, factory target), best overall
    score first."""
    groups: dict[tuple[str, str, str], dict[tuple[str, str], dict]] = defaultdict(dict)
    for rec in records:
        s = rec["suite"]
        key = (str(s["name"]), str(s["version"]), str(s["hash"]))
        old = groups[key].get(_row_key(rec))
        if old is None or str(rec.get("created_utc", "")) >= str(old.get("created_utc", "")):
            groups[key][_row_key(rec)] = rec

    def score(r: dict) -> float:
        v = (r.get("overall") or {}).get("score")
        complete = (r.get("overall") or {}).get("complete", False)
        return (0 if complete else -1e6) + (v if isinstance(v, int | float) else -1e9)

    return {
        k: sorted(v.values(), key=lambda r: (-score(r), r["name"]))
        for k, v in sorted(groups.items())
    }


def _task_names(recs: list[dict]) -> list[str]:
    names: list[str] = []
    for r in recs:
        for t in [*r.get("task_order", []), *r.get("tasks", {})]:
            if t not in names:
                names.append(t)
    return names


Table = tuple[str, list[str], list[list[str]]]

#: columns of a task table
_TASK_HEADER: list[str] = [
    "predictor", "early acc. % (95 % CI)", "M1 %", "M2 %", "M4 20/40/60/80 %", "NLL",
    "Brier", "update ms (median / p95)", "online @op: correct %", "conflict %",
    "decision s", "reward", "TI", "extra",
]  # fmt: skip


def _overall_table(recs: list[dict], tasks: list[str]) -> Table:
    header = ["#", "predictor", "overall (95 % CI)", *tasks, "latency flag", "status",
              "provenance"]  # fmt: skip
    rows = []
    rank = 0
    for r in recs:
        ov = r.get("overall") or {}
        complete = ov.get("complete", False)
        rank += 1 if complete else 0
        cells = [str(rank) if complete else "–", _label(r)]
        cells.append(_ci({"mean": ov.get("score"), "ci": ov.get("ci")}) if "score" in ov else "–")
        flags = []
        for t in tasks:
            b = r["tasks"].get(t) or {}
            if b.get("status") == "ok":
                cells.append(_f(b["primary"]["mean"]))
                if b.get("latency_ms", {}).get("flag"):
                    flags.append(t)
            else:
                cells.append(f"failed ({(b.get('failure') or {}).get('cause', '?')})")
        cells.append(", ".join(flags) if flags else "no")
        cells.append(str(r.get("status", "?")))
        cells.append(provenance(r))
        rows.append(cells)
    return ("Overall", header, rows)


def _extra(b: dict[str, Any]) -> str:
    """Seen/unseen split and forecast errors of a task block, when it has them."""
    extra = []
    if "primary_unseen" in b:
        extra.append(
            f"seen {_f(b['primary_seen']['mean'])} / unseen {_f(b['primary_unseen']['mean'])}"
        )
    if "forecast" in b:
        fc = b["forecast"]
        extra.append(f"MPJPE {_f(fc['mpjpe_m'] * 100)} cm, FDE {_f(fc['fde_m'] * 100)} cm")
    return "; ".join(extra)


def _task_row(r: dict[str, Any], b: dict[str, Any]) -> list[str]:
    if b.get("status") != "ok":
        msg = b.get("message", "failed")
        return [_label(r), "failed: " + msg.splitlines()[0][:160]] + [""] * 12
    lat = b.get("latency_ms", {})
    flag = " ⚠ >8.3 ms" if lat.get("flag") else ""
    m4 = "/".join(_f((b["m4"].get(k) or {}).get("mean"), 0) for k in b["m4"])
    op = (b.get("online") or {}).get("operating_point") or {}

    def online(key: str, nd: int) -> str:
        return _f((op.get(key) or {}).get("mean"), nd) if op else "–"

    return [
        _label(r),
        _ci(b["primary"]),
        _f(b["m1"]["mean"]),
        _f(b["m2"]["mean"]),
        m4,
        _f(b["nll"]["mean"], 2),
        _f(b["brier"]["mean"], 3),
        f"{_f(lat.get('median'), 3)} / {_f(lat.get('p95'), 3)}{flag}",
        _ci(op.get("correct"), 0) if op else "–",
        online("conflict", 0),
        online("decision_time_s", 2),
        online("reward", 2),
        online("ti", 1),
        _extra(b),
    ]


def tables(recs: list[dict[str, Any]]) -> list[Table]:
    """(title, header, rows) of the overall table and of each task table of one suite group
    (`group_results`)."""
    tasks = _task_names(recs)
    out = [_overall_table(recs, tasks)]
    for t in tasks:
        rows = [_task_row(r, r["tasks"][t]) for r in recs if r["tasks"].get(t)]
        out.append((f"Task `{t}`", list(_TASK_HEADER), rows))
    return out


def md_table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table (``|`` in cells escaped)."""

    def esc(c: str) -> str:
        return c.replace("|", "\\|")

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _group_intro(key: tuple[str, str, str], recs: list[dict]) -> list[str]:
    name, version, h = key
    doc = next((r.get("primary_score") for r in recs if r.get("primary_score")), "")
    return [
        f"## Suite `{name}` v{version} (hash `{h}`)",
        "",
        f"Primary score: {doc}. Overall = mean over tasks; 95 % CIs are percentile bootstraps "
        "over reaches and seeds. Latency flag: the 95th percentile of the per-update latency "
        "exceeds one frame at 120 Hz (8.3 ms); it is timed by the parent (the round trip minus "
        "the pipe overhead), in records older than the jail by the predictor's process. Online: "
        "`ThresholdCommit` at the suite's operating threshold in the task's env. Provenance: "
        "*sealed* rows ran on hidden test sets (an official run); *public seeds, "
        "self-reported* rows ran on the published seeds, which anyone can regenerate; a row "
        "that is not *signed* by this leaderboard's key is marked ⚠ in every table. "
        f"Results: {len(recs)}.",
        "",
    ]


def render_markdown(records: list[dict[str, Any]], skipped: list[str]) -> str:
    """The LEADERBOARD.md text."""
    lines = ["# reach-envs leaderboard", ""]
    groups = group_results(records)
    if not groups:
        lines += ["No results yet. Run `reach-leaderboard run --suite quick`.", ""]
    for key, recs in groups.items():
        lines += _group_intro(key, recs)
        for title, header, rows in tables(recs):
            lines += [f"### {title}", "", md_table(header, rows), ""]
        cmds = sorted({r.get("command", "") for r in recs if r.get("command")})
        if cmds:
            lines += ["Produced by: " + "; ".join(f"`{c}`" for c in cmds), ""]
    if skipped:
        lines += ["## Skipped files", ""] + [f"- {s}" for s in skipped] + [""]
    return "\n".join(lines)


# -- plots -----------------------------------------------------------------------------------------


def _png(fig: Any) -> str:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, bbox_inches="tight")
    import matplotlib.pyplot as plt

    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _plots(recs: list[dict]) -> list[tuple[str, str]]:
    """(caption, base64 PNG) of the group's plots."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = []
    for t in _task_names(recs):
        ok = [(r, r["tasks"][t]) for r in recs if (r["tasks"].get(t) or {}).get("status") == "ok"]
        if not ok:
            continue
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
        for r, b in ok:
            a1.plot(
                [100 * g for g in b["curve_grid"]],
                [v if v is not None else math.nan for v in b["curve_time"]],
                label=r["name"],
            )
            fr = b.get("front_offline") or []
            (line,) = a2.plot(
                [row["decision_fraction"] * 100 for row in fr],
                [row["accuracy"] for row in fr],
                marker=".",
                label=f"{r['name']} (offline)",
            )
            on = (b.get("online") or {}).get("front") or []
            if on:
                a2.scatter(
                    [(row["decision_fraction"]["mean"] or math.nan) * 100 for row in on],
                    [row["correct"]["mean"] for row in on],
                    marker="x",
                    color=line.get_color(),
                )
        a1.set(xlabel="% of the reach (time)", ylabel="accuracy %", title=f"{t}: accuracy")
        a2.set(
            xlabel="decision time, % of the reach",
            ylabel="accuracy of the commit %",
            title=f"{t}: accuracy–decision-time front (x: online)",
        )
        a1.legend(fontsize=6)
        a1.grid(alpha=0.3)
        a2.grid(alpha=0.3)
        out.append((f"Task {t}", _png(fig)))
    for r in recs:
        surf = (r.get("extras") or {}).get("performance_surface")
        if not surf:
            continue
        fig, ax = plt.subplots(figsize=(5, 3.6))
        im = ax.imshow(
            surf["accuracy"],
            aspect="auto",
            origin="lower",
            extent=(0, 100, min(surf["train_sizes"]) - 0.5, max(surf["train_sizes"]) + 0.5),
            vmin=0,
            vmax=100,
            cmap="viridis",
        )
        fig.colorbar(im, ax=ax, label="accuracy %")
        ax.set(
            xlabel="% of the reach",
            ylabel="training reaches per class",
            title=f"{r['name']} performance surface ({surf.get('layout', '')})",
        )
        out.append((f"{r['name']} performance surface", _png(fig)))
    return out


def _html_table(header: list[str], rows: list[list[str]]) -> str:
    def cell(c: str) -> str:
        return html.escape(c).replace("*(", "<i>(").replace(")*", ")</i>")

    h = "".join(f"<th>{html.escape(c)}</th>" for c in header)
    body = "".join("<tr>" + "".join(f"<td>{cell(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f"<table><thead><tr>{h}</tr></thead><tbody>{body}</tbody></table>"


def render_html(records: list[dict[str, Any]], skipped: list[str], *, plots: bool = True) -> str:
    """The index.html text (tables and embedded plots)."""
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'><title>reach-envs leaderboard</title>",
        "<style>body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;"
        "font-size:12px;margin-bottom:1.5em}td,th{border:1px solid #ccc;padding:3px 6px}"
        "th{background:#eee}img{max-width:100%}</style></head><body>",
        "<h1>reach-envs leaderboard</h1>",
    ]
    groups = group_results(records)
    if not groups:
        parts.append("<p>No results yet. Run <code>reach-leaderboard run --suite quick</code>.</p>")
    for key, recs in groups.items():
        intro = _group_intro(key, recs)
        parts.append(f"<h2>{html.escape(intro[0].lstrip('# '))}</h2>")
        parts.append(f"<p>{html.escape(intro[2])}</p>")
        for title, header, rows in tables(recs):
            parts.append(f"<h3>{html.escape(title)}</h3>")
            parts.append(_html_table(header, rows))
        if plots:
            for caption, b64 in _plots(recs):
                parts.append(
                    f"<figure><img alt='{html.escape(caption)}' src='data:image/png;base64,"
                    f"{b64}'><figcaption>{html.escape(caption)}</figcaption></figure>"
                )
    if skipped:
        parts.append("<h2>Skipped files</h2><ul>")
        parts += [f"<li>{html.escape(s)}</li>" for s in skipped]
        parts.append("</ul>")
    parts.append("</body></html>")
    return "\n".join(parts)


def render(
    results_dir: str | os.PathLike[str] | None = None,
    md_path: str | os.PathLike[str] | None = None,
    html_path: str | os.PathLike[str] | None = None,
    *,
    plots: bool = True,
) -> tuple[Path, Path, list[str]]:
    """Write LEADERBOARD.md and index.html from the store (each path defaults to the
    leaderboard's home, `default_home`); returns both paths and the warnings of skipped files."""
    records, skipped = load_results(results_dir)
    records, left_off = admissible(records)
    skipped = [*skipped, *left_off]
    home = default_home()
    md = Path(md_path) if md_path is not None else home / "LEADERBOARD.md"
    ht = Path(html_path) if html_path is not None else home / "index.html"
    atomic_write(md, render_markdown(records, skipped))
    atomic_write(ht, render_html(records, skipped, plots=plots))
    return md, ht, skipped
