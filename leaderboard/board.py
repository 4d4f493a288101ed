"""Render the board: ``LEADERBOARD.md`` and ``index.html`` (by default in the leaderboard's home,
`leaderboard.store.default_home`; the committed board is ``docs/board/``).

Results are grouped by suite (name, version, content hash): scores of different suite versions
are never mixed in one table. Within a group the newest result of each row (display name and
factory target) is shown; a submission's record under a built-in's name is left off
(`admissible`). Every row says how far it can be trusted (the overall table's ``provenance``):
sealed (hidden test sets) or "public seeds, self-reported", its signature (`leaderboard.store`;
a row that is not signed is marked in every table) and a missing network isolation.

Each group has an overall table ranked by the commit score with its 95 % CI (records without
one after, by their overall score), with reference rows for never committing and the oracle,
and per task a commit table (the online statistics with CIs and each seed's tuned rule) and an
offline table (`leaderboard.board_tables`). The HTML page adds PNG plots embedded as base64
(`leaderboard.plots`): per task the online accuracy against the decision time of every row's
tuned rule over its offline front, and PFT's performance surface (when a PFT result carries
one). Unreadable or foreign files in the store are skipped with a warning, listed at the bottom.
"""

from __future__ import annotations

import html
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

from human_models.fileio import atomic_write
from leaderboard.board_tables import (
    Table,
    commit_ranked,
    offline_ok,
    online_stats,
    provenance,
    rank_key,
    tables,
    task_names,
)
from leaderboard.store import default_home, load_results

__all__ = [
    "Table", "admissible", "group_results", "md_table", "provenance", "render", "render_html",
    "render_markdown", "tables",
]  # fmt: skip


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

    return {k: sorted(v.values(), key=rank_key) for k, v in sorted(groups.items())}


def md_table(header: list[str], rows: list[list[str]]) -> str:
    """A Markdown table (``|`` in cells escaped)."""

    def esc(c: str) -> str:
        return c.replace("|", "\\|")

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(esc(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def _group_intro(key: tuple[str, str, str], recs: list[dict]) -> tuple[str, str]:
    """The group's heading and the paragraph above its tables (the score it is ranked by)."""
    name, version, h = key
    doc = next((r.get("primary_score") for r in recs if r.get("primary_score")), "")
    if any(commit_ranked(r) for r in recs):
        ranked = (
            f"Ranked by the commit score ({doc}); rows without an online part on every task "
            "follow, by their early accuracy. The reference rows are computed from the "
            "records' reference returns: never committing (R_none) scores 0 and the oracle "
            "committing to the true target at once (R_oracle) 100; the task tables give both "
            "mean returns. Early accuracy is scored on the people held out of training (new "
            "people), and on the seen people's test reaches; front AUC is the area under the "
            "offline accuracy–decision-fraction front (%). A task's commit table gives each "
            "row's tuned commit rule per seed (tuned on validation reaches, never on a test "
            "reach) and its online statistics (decision time over committed episodes). "
        )
    else:
        ranked = f"Ranked by the overall score (the mean over tasks of: {doc}). "
    text = (
        ranked + "95 % CIs are percentile bootstraps over seeds and reaches or episodes. "
        "Latency ⚠: the 95th percentile of the per-update latency exceeds one frame at 120 Hz "
        "(8.3 ms); it is timed by the parent (the round trip minus the pipe overhead), in "
        "records older than the jail by the predictor's process. Provenance: *sealed* rows ran "
        "on hidden test sets (an official run); *public seeds, self-reported* rows ran on the "
        "published seeds, which anyone can regenerate; a row that is not *signed* by this "
        "leaderboard's key is marked ⚠ in every table. Policy rows (an RL policy commits) have "
        f"no offline scores (–). Results: {len(recs)}."
    )
    return f"Suite `{name}` v{version} (hash `{h}`)", text


def render_markdown(records: list[dict[str, Any]], skipped: list[str]) -> str:
    """The LEADERBOARD.md text."""
    lines = ["# reach-envs leaderboard", ""]
    groups = group_results(records)
    if not groups:
        lines += ["No results yet. Run `reach-leaderboard run --suite quick`.", ""]
    for key, recs in groups.items():
        title, text = _group_intro(key, recs)
        lines += [f"## {title}", "", text, ""]
        for title, header, rows in tables(recs):
            lines += [f"### {title}", "", md_table(header, rows), ""]
        cmds = sorted({r.get("command", "") for r in recs if r.get("command")})
        if cmds:
            lines += ["Produced by: " + "; ".join(f"`{c}`" for c in cmds), ""]
    if skipped:
        lines += ["## Skipped files", ""] + [f"- {s}" for s in skipped] + [""]
    return "\n".join(lines)


# -- plots -----------------------------------------------------------------------------------------

#: (alt text and caption, legend labels, base64 PNG) of one embedded plot
Plot = tuple[str, list[str], str]


def task_plot_caption(task: str) -> str:
    """Alt text and caption of a task's plot."""
    return f"Task {task}: online accuracy against decision time"


def _plots(recs: list[dict]) -> list[Plot]:
    """The group's plots: one per task with a scored row, then the performance surfaces. A
    row keeps its colour and marker (`leaderboard.plots.row_style`) in every task's plot."""
    from leaderboard.plots import commit_figure, png_base64, surface_figure

    out: list[Plot] = []
    for t in task_names(recs):
        rows = [
            (str(r["name"]), b, i)
            for i, r in enumerate(recs)
            if offline_ok(b := r["tasks"].get(t) or {}) or online_stats(b)
        ]
        if rows:
            fig, labels = commit_figure(t, rows)
            out.append((task_plot_caption(t), labels, png_base64(fig)))
    for r in recs:
        if surf := (r.get("extras") or {}).get("performance_surface"):
            fig = surface_figure(str(r["name"]), surf)
            out.append((f"{r['name']} performance surface", [], png_base64(fig)))
    return out


def _figure(caption: str, labels: list[str], b64: str) -> str:
    """An embedded plot; a task plot's caption explains it and lists its legend."""
    text = caption
    if labels:
        text += (
            ". Points: each row's tuned commit rule on the test episodes (95 % CI bars); lines: "
            "its offline front; right: offline accuracy over the reach. Legend: "
            + ", ".join(labels)
        )
    return (
        f"<figure><img alt='{html.escape(caption)}' src='data:image/png;base64,{b64}'>"
        f"<figcaption>{html.escape(text)}</figcaption></figure>"
    )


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
        title, text = _group_intro(key, recs)
        parts.append(f"<h2>{html.escape(title)}</h2>")
        parts.append(f"<p>{html.escape(text)}</p>")
        for title, header, rows in tables(recs):
            parts.append(f"<h3>{html.escape(title)}</h3>")
            parts.append(_html_table(header, rows))
        if plots:
            parts += [_figure(*plot) for plot in _plots(recs)]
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
