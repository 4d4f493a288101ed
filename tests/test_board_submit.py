"""`submit` prints the stored board of its suite with the rank the submission has there (not a
one-row table), and `render` writes the figures next to the page and removes stale ones."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

from test_board import REFS, _block, _record

from leaderboard.cli.board import submit
from leaderboard.protocol.results import RESULT_SCHEMA_VERSION, overall_score
from leaderboard.protocol.store import load_results, save_result
from leaderboard.publish.board import board_rank, render

FIX = Path(__file__).parent / "fixtures" / "bad_predictors.py"
_spec = importlib.util.spec_from_file_location("bad_predictors_submit", FIX)
bad = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bad)  # type: ignore[union-attr]


def _stored(name: str, early: float, suite) -> dict:
    """A record of `suite`'s identity scored offline only (ranked by its early accuracy)."""
    task = suite.tasks[0].name
    block = {**_block("sort_bins", early, None, []), "task": task}
    rec = _record(name, {task: block}, overall=None)
    rec["overall"] = {"n_tasks": 1, "complete": True, **overall_score([rec["tasks"][task]])}
    rec["suite"] = {"name": suite.name, "version": suite.version, "hash": suite.content_hash()}
    rec["schema_version"] = RESULT_SCHEMA_VERSION
    return rec


def test_submit_prints_the_rank_among_the_stored_records(tmp_path: Path, capsys) -> None:
    suite = bad.tiny_suite()
    store = tmp_path / "results"
    for name, early in (("best_stub", 99.0), ("worst_stub", 1.0)):
        save_result(_stored(name, early, suite), store)
    other = _stored("other_suite", 50.0, suite)
    other["suite"]["hash"] = "0" * 16  # another suite version: never on this board
    save_result(other, store)
    code = submit(
        f"{FIX}:good",
        "mine",
        suite,
        results_dir=store,
        md_path=tmp_path / "B.md",
        html_path=tmp_path / "index.html",
        online=False,
        progress=False,
    )
    out = capsys.readouterr().out
    assert code == 0
    rows = [line for line in out.splitlines() if line.startswith("| ")]
    ranked = [(r.split("|")[1].strip(), r.split("|")[2].strip()) for r in rows[1:]]
    assert ranked == [("1", "best_stub"), ("2", "mine"), ("3", "worst_stub")]
    assert "mine ranks 2 of 3 on suite tiny" in out and "other_suite" not in out
    # the same rank from the stored records alone
    recs, _ = load_results(store)
    mine = next(r for r in recs if r["name"] == "mine")
    assert board_rank(recs, mine)[1] == "2"
    assert board_rank([r for r in recs if r is not mine], mine)[1] == "2"  # not stored yet


def test_render_writes_figures_next_to_the_page_and_drops_stale_ones(tmp_path: Path) -> None:
    early = _record("early_bird", {t: _block(t, 90.0, None, []) for t in REFS})
    save_result({**early, "schema_version": RESULT_SCHEMA_VERSION}, tmp_path / "results")
    plots = tmp_path / "site" / "plots"
    plots.mkdir(parents=True)
    (plots / "quick-v3-00000000-gone-commit.svg").write_text("<svg/>")
    (plots / "logo.svg").write_text("<svg/>")  # not a board figure: kept
    md, ht, _ = render(
        tmp_path / "results", tmp_path / "LEADERBOARD.md", tmp_path / "site" / "index.html"
    )
    names = sorted(p.name for p in plots.glob("*.svg"))
    assert names == ["logo.svg", *sorted(f"quick-v3-33333333-{t}-commit.svg" for t in REFS)]
    page = ht.read_text(encoding="utf-8")
    assert sorted(re.findall(r"<img alt='[^']*' src='(plots/[^']+)'", page)) == [
        f"plots/{n}" for n in names if n != "logo.svg"
    ]
    first = {p.name: p.read_bytes() for p in plots.glob("*.svg")}
    render(tmp_path / "results", tmp_path / "LEADERBOARD.md", ht)  # the same bytes again
    assert {p.name: p.read_bytes() for p in plots.glob("*.svg")} == first
    links = re.findall(r"\]\(([^)]+\.svg)\)", md.read_text(encoding="utf-8"))
    assert links and all(link.startswith("site/plots/") for link in links)
    assert all((md.parent / link).is_file() for link in links)


def test_cli_render_points_at_the_figures(tmp_path: Path, capsys) -> None:
    from leaderboard.cli.board import main

    early = _record("early_bird", {t: _block(t, 90.0, None, []) for t in REFS})
    save_result({**early, "schema_version": RESULT_SCHEMA_VERSION}, tmp_path / "results")
    args = [
        "render",
        "--results",
        str(tmp_path / "results"),
        "--md",
        str(tmp_path / "B.md"),
        "--html",
        str(tmp_path / "index.html"),
    ]
    assert main(args) == 0
    assert f"(figures in {tmp_path / 'plots'})" in capsys.readouterr().out
    assert len(list((tmp_path / "plots").glob("*-commit.svg"))) == len(REFS)
