"""Render the board: ``LEADERBOARD.md`` and ``index.html`` (by default in the leaderboard's home,
`leaderboard.protocol.store.default_home`; the committed board is ``docs/board/``).

Results are grouped by suite (name, version, content hash): scores of different suite versions
are never mixed in one table. Within a group the newest result of each row (display name and
factory target) is shown; a submission's record under a built-in's name is left off
(`admissible`). Every row says how far it can be trusted (the overall table's ``provenance``):
sealed (hidden test sets) or "public seeds, self-reported", its signature
(`leaderboard.protocol.store`; a row that is not signed is marked in every table) and a missing
network isolation.

Each group has an overall table ranked by the commit score with its 95 % CI (records without one
after, by their overall score), with reference rows for never committing and the oracle, and per
task a commit table (the online statistics with CIs and each seed's tuned rule) and an offline table
(`leaderboard.publish.board_tables`, with the ECE of its reliability diagram). Both files show SVG
figures written next to them (``plots/*.svg``, `leaderboard.publish.plots`): per task the online
accuracy against the decision time of every row's tuned rule over its offline front, its reliability
diagram (rows whose records carry one), and PFT's performance surface (when a PFT result carries
one). A row has one colour and marker in every figure (`styles`). The HTML page is rendered from the
Jinja2 template ``leaderboard/publish/templates/board.html.j2`` (autoescaped; the Markdown code
spans and emphasis of titles and cells become ``<code>`` and ``<em>``, all else is escaped); its
tables sort by a click (or Enter) on a column header. Unreadable or foreign files in the store are
skipped with a warning, listed at the bottom.
"""

from __future__ import annotations

import os
import re
from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from markupsafe import Markup, escape

from human_models.fileio import atomic_write
from leaderboard.protocol.store import default_home, load_results
from leaderboard.publish.board_tables import (
    Table,
    commit_ranked,
    commit_table,
    label,
    offline_ok,
    offline_table,
    online_stats,
    overall_table,
    provenance,
    rank_key,
    tables,
    task_names,
)
from leaderboard.trust.names import md_text, md_unescape

__all__ = [
    "BoardPlot",
    "Table",
    "admissible",
    "board_plots",
    "board_rank",
    "group_results",
    "inline_markdown",
    "md_table",
    "provenance",
    "render",
    "render_html",
    "render_markdown",
    "styles",
    "tables",
]

#: the folder of the figures, next to the page
PLOT_DIR = "plots"
GroupKey = tuple[str, str, str]


def admissible(records: list[dict[str, Any]]) -> tuple[list[dict[str, Any]], list[str]]:
    """The records the board may show, and one note per record left off: a submission under a
    built-in's name (`leaderboard.execution.entries.reserved_names`), or a built-in row whose
    factory is
    not a built-in."""
    from leaderboard.execution.entries import name_key, reserved_names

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


def _row_key(rec: Mapping[str, Any]) -> tuple[str, str]:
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


# -- figures -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BoardPlot:
    """One SVG figure of the board.

    Attributes:
        name: file name in the plot folder (`PLOT_DIR`).
        alt: alt text (also the start of the caption).
        caption: what the figure shows, with its legend.
        labels: the legend's entries.
        svg: the SVG text.
        group: the suite group (name, version, hash) it belongs to.
        task: its task (None: a performance surface).
    """

    name: str
    alt: str
    caption: str
    labels: tuple[str, ...]
    svg: str
    group: GroupKey
    task: str | None = None


def styles(records: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """(colour, marker) per row name over every record of the board (`leaderboard.publish.plots.
    row_styles`): the built-in rows have fixed slots, so a predictor looks the same in every
    figure and every render."""
    from leaderboard.execution.entries import BUILTIN_PREDICTORS, REFERENCE_ROWS
    from leaderboard.publish.plots import row_styles

    return row_styles([str(r["name"]) for r in records], [*BUILTIN_PREDICTORS, *REFERENCE_ROWS])


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "-", text).strip("-")


def task_plot_caption(task: str) -> str:
    """Alt text of a task's commit figure."""
    return f"Task {task}: online accuracy against decision time"


#: what a reliability diagram shows (its caption, before the legend)
RELIABILITY_CAPTION = (
    "Left: per bin of the top probability (10 equal bins), the accuracy of the top target "
    "against the bin's mean confidence over the primary protocol's test frames; the dashed "
    "diagonal is perfect calibration. Right: frames per bin. "
    "ECE = Σ_b (n_b/N)·|accuracy_b − confidence_b|."
)
#: what a commit figure shows (its caption, before the legend)
COMMIT_CAPTION = (
    "Points: each row's tuned commit rule on the test episodes (95 % CI bars); lines: its "
    "offline front; right: offline accuracy over the reach."
)


def _task_plots(key: GroupKey, recs: list[dict], task: str, style: Mapping) -> list[BoardPlot]:
    """A task's commit figure and, when a row carries one, its reliability diagram."""
    from leaderboard.publish.plots import commit_figure, reliability_figure, svg_text

    stem = _slug(f"{key[0]}-v{key[1]}-{key[2][:8]}-{task}")
    rows = [
        (str(r["name"]), b, style[str(r["name"])])
        for r in recs
        if offline_ok(b := r["tasks"].get(task) or {}) or online_stats(b)
    ]
    if not rows:
        return []
    fig, labels = commit_figure(task, rows)
    alt = task_plot_caption(task)
    cap = f"{alt}. {COMMIT_CAPTION} Legend: {', '.join(labels)}"
    out = [BoardPlot(f"{stem}-commit.svg", alt, cap, tuple(labels), svg_text(fig), key, task)]
    rel = [row for row in rows if (row[1].get("reliability") or {}).get("count")]
    if rel:
        fig, labels = reliability_figure(task, rel)
        alt = f"Task {task}: reliability diagram"
        cap = f"{alt}. {RELIABILITY_CAPTION} Legend: {', '.join(labels)}"
        if missing := [r[0] for r in rows if r not in rel]:
            cap += f". No diagram in the records of: {', '.join(missing)}"
        svg = svg_text(fig)
        out.append(BoardPlot(f"{stem}-reliability.svg", alt, cap, tuple(labels), svg, key, task))
    return out


def board_plots(records: list[dict[str, Any]]) -> list[BoardPlot]:
    """Every figure of the board: per group and task its commit figure and reliability
    diagram, then the group's performance surfaces."""
    from leaderboard.publish.plots import surface_figure, svg_text

    style = styles(records)
    out: list[BoardPlot] = []
    for key, recs in group_results(records).items():
        for t in task_names(recs):
            out += _task_plots(key, recs, t, style)
        for r in recs:
            if surf := (r.get("extras") or {}).get("performance_surface"):
                fig, labels = surface_figure(str(r["name"]), surf)
                alt = f"{r['name']} performance surface"
                cap = f"{alt}: accuracy by fraction of the reach and training-set size. Legend: "
                cap += ", ".join(labels)
                name = _slug(f"{key[0]}-v{key[1]}-{key[2][:8]}-{r['name']}-surface.svg")
                out.append(BoardPlot(name, alt, cap, tuple(labels), svg_text(fig), key))
    return out


def write_plots(figures: Sequence[BoardPlot], folder: str | os.PathLike[str]) -> list[Path]:
    """Write each figure to `folder` (atomically) and remove the board figures there (named
    ``*-commit.svg``, ``*-reliability.svg`` or ``*-surface.svg``) that this render has not (an
    earlier render's); other files are left alone."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for f in figures:
        atomic_write(folder / f.name, f.svg)
        paths.append(folder / f.name)
    keep = {f.name for f in figures}
    for old in folder.glob("*.svg"):
        if old.name not in keep and re.search(r"-(commit|reliability|surface)\.svg$", old.name):
            old.unlink(missing_ok=True)
    return paths


# -- the two pages --------------------------------------------------------------------------------


_EMPHASIS = re.compile(r"(?<![\w*])\*(?=\S)([^*]+?)(?<=\S)\*(?![\w*])")


def inline_markdown(text: str) -> Markup:
    """`text` as safe HTML: Markdown code spans (backticks) become ``<code>``, ``*emphasis*``
    ``<em>``; the entities of user text (`leaderboard.trust.names.md_text`) are decoded, then
    everything is escaped."""
    parts = re.split(r"`([^`]+)`", str(text))
    out = []
    for i, part in enumerate(parts):
        if i % 2:
            out.append(f"<code>{escape(part)}</code>")
            continue
        pieces = _EMPHASIS.split(part)  # emphasis of trusted text (user text has no raw `*`)
        for j, piece in enumerate(pieces):
            html_ = str(escape(md_unescape(piece)))  # `md_text`'s entities back to characters
            out.append(f"<em>{html_}</em>" if j % 2 else html_)
    return Markup("".join(out))


def _sections(recs: list[dict]) -> tuple[Table, list[tuple[str, list[Table]]]]:
    """The overall table and, per task, its commit and offline tables."""
    tasks = task_names(recs)
    per_task = [(t, [commit_table(recs, t), offline_table(recs, t)]) for t in tasks]
    return overall_table(recs, tasks), per_task


def _href(folder: Path, page: Path) -> str:
    return Path(os.path.relpath(folder, page.parent)).as_posix()


def render_markdown(
    records: list[dict[str, Any]],
    skipped: list[str],
    figures: Sequence[BoardPlot] = (),
    plot_href: str = PLOT_DIR,
) -> str:
    """The LEADERBOARD.md text; `figures` are linked per task from `plot_href`."""
    lines = ["# reach-envs leaderboard", ""]
    groups = group_results(records)
    if not groups:
        lines += ["No results yet. Run `reach-leaderboard run --suite quick`.", ""]
    for key, recs in groups.items():
        title, text = _group_intro(key, recs)
        lines += [f"## {title}", "", text, ""]
        overall, per_task = _sections(recs)
        figs = [f for f in figures if f.group == key]
        for task, tabs in [(None, [overall]), *per_task]:
            for title, header, rows in tabs:
                lines += [f"### {title}", "", md_table(header, rows), ""]
            lines += [f"![{f.alt}]({plot_href}/{f.name})\n" for f in figs if f.task == task]
        cmds = sorted({r.get("command", "") for r in recs if r.get("command")})
        if cmds:
            lines += ["Produced by: " + "; ".join(f"`{c}`" for c in cmds), ""]
    if skipped:
        lines += ["## Skipped files", ""] + [f"- {md_text(s)}" for s in skipped] + [""]
    return "\n".join(lines)


def _page_table(table: Table, prefix: str) -> dict[str, Any]:
    title, header, rows = table
    tid = f"{prefix}-{_slug(title.replace('`', '')).lower()}"
    return {"title": title, "id": tid, "header": header, "rows": rows}


def _page_figure(f: BoardPlot, plot_href: str) -> dict[str, Any]:
    return {
        "src": f"{plot_href}/{f.name}",
        "alt": f.alt,
        "caption": f.caption,
        "labels": list(f.labels),
    }


def _page_groups(records: list[dict], figures: Sequence[BoardPlot], plot_href: str) -> list[dict]:
    """The template's groups: intro, overall table, per task its tables and figures."""
    out = []
    for key, recs in group_results(records).items():
        title, text = _group_intro(key, recs)
        overall, per_task = _sections(recs)
        figs = [f for f in figures if f.group == key]
        gid = _slug(f"{key[0]}-v{key[1]}-{key[2][:8]}").lower()
        out.append(
            {
                "id": gid,
                "title": title,
                "intro": text,
                "overall": _page_table(overall, gid),
                "tasks": [
                    {
                        "name": t,
                        "id": f"{gid}-{_slug(t).lower()}",
                        "tables": [_page_table(tab, gid) for tab in tabs],
                        "figures": [_page_figure(f, plot_href) for f in figs if f.task == t],
                    }
                    for t, tabs in per_task
                ],
                "surfaces": [_page_figure(f, plot_href) for f in figs if f.task is None],
                "commands": sorted({r.get("command", "") for r in recs if r.get("command")}),
            }
        )
    return out


def render_html(
    records: list[dict[str, Any]],
    skipped: list[str],
    *,
    plots: bool = True,
    figures: Sequence[BoardPlot] | None = None,
    plot_href: str = PLOT_DIR,
) -> str:
    """The index.html text: the template filled with the tables and the figures' references
    (`figures`, default `board_plots` when `plots`; their files are written by `render`)."""
    from jinja2 import Environment, PackageLoader, StrictUndefined

    if figures is None:
        figures = board_plots(records) if plots else []
    env = Environment(
        loader=PackageLoader("leaderboard.publish", "templates"),
        autoescape=True,
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters["md"] = inline_markdown
    page = env.get_template("board.html.j2")
    return page.render(groups=_page_groups(records, figures, plot_href), skipped=skipped)


def board_rank(records: list[dict[str, Any]], rec: Mapping[str, Any]) -> tuple[Table, str]:
    """The overall table of `rec`'s suite group on the board of `records` (the stored records;
    `rec` is added when its row is not among them) and the rank of `rec`'s row in it ("–": an
    incomplete row, ranked after the complete ones)."""
    records, _ = admissible(list(records))
    s = rec["suite"]
    recs = group_results(records).get((str(s["name"]), str(s["version"]), str(s["hash"])), [])
    shown: Mapping[str, Any] | None = next((r for r in recs if _row_key(r) == _row_key(rec)), None)
    if shown is None:
        shown, recs = rec, sorted([*recs, dict(rec)], key=rank_key)
    table = _sections(recs)[0]
    rank = next((row[0] for row in table[2] if row[1] == label(shown)), "–")
    return table, rank


def render(
    results_dir: str | os.PathLike[str] | None = None,
    md_path: str | os.PathLike[str] | None = None,
    html_path: str | os.PathLike[str] | None = None,
    *,
    plots: bool = True,
) -> tuple[Path, Path, list[str]]:
    """Write LEADERBOARD.md, index.html and the figures (``plots/`` next to index.html) from
    the store (each path defaults to the leaderboard's home, `default_home`); returns both
    paths and the warnings of skipped files."""
    records, skipped = load_results(results_dir)
    records, left_off = admissible(records)
    skipped = [*skipped, *left_off]
    home = default_home()
    md = Path(md_path) if md_path is not None else home / "LEADERBOARD.md"
    ht = Path(html_path) if html_path is not None else home / "index.html"
    figures = board_plots(records) if plots else []
    folder = ht.parent / PLOT_DIR
    if plots:
        write_plots(figures, folder)
    md_text = render_markdown(records, skipped, figures, _href(folder, md))
    atomic_write(md, md_text)
    atomic_write(ht, render_html(records, skipped, figures=figures, plot_href=PLOT_DIR))
    return md, ht, skipped
