"""The rendered board page in a real headless browser (the system chromium, driven by
Playwright): no console errors, every figure loads, headers sort their table by a click or
the keyboard, a mobile viewport, no Markdown syntax left in the visible text, a legend on
every figure and one distinct colour per row. Records are built by hand (`test_board`), so no
predictor runs."""

from __future__ import annotations

import copy
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from test_board import REFS, _old, _pair, _policy

from human_models.fileio import to_jsonable
from leaderboard.protocol.reliability import Reliability, reliability_sums
from leaderboard.protocol.results import RESULT_SCHEMA_VERSION
from leaderboard.protocol.store import save_result
from leaderboard.publish.board import render, styles

CHROMIUM = Path("/usr/bin/chromium")
SVG = "{http://www.w3.org/2000/svg}"
pytestmark = pytest.mark.skipif(
    not CHROMIUM.exists(), reason=f"no system chromium at {CHROMIUM} (apt-get install chromium)"
)


def _reliability(sharpen: float, seed: int) -> dict[str, Any]:
    """The reliability block of 2000 frames of a calibrated (`sharpen` 1) or over-confident
    belief over 4 targets."""
    rng = np.random.default_rng(seed)
    p = rng.dirichlet(np.full(4, 0.7), size=2000)
    correct = rng.uniform(size=2000) < p.max(axis=1)
    shown = p.max(axis=1) ** (1 / sharpen)
    return to_jsonable(Reliability.of(*reliability_sums(shown, correct)).as_dict(), digits=5)


def _records() -> list[dict[str, Any]]:
    early, steady = _pair()
    for i, (rec, sharpen) in enumerate(((early, 3.0), (steady, 1.0))):
        for t in REFS:
            rec["tasks"][t]["reliability"] = _reliability(sharpen, i)
    older = copy.deepcopy(steady)  # a record made before the diagram was stored
    older["name"], older["predictor"]["target"] = "no_diagram", "builtin:no_diagram"
    for b in older["tasks"].values():
        b.pop("reliability")
        b["primary"]["mean"] = 65.0
    policy = _policy()
    policy["predictor"]["target"] = "runs/ppo_run"  # a trained run, not a built-in
    return [early, steady, older, policy, _old("old_low", 30.0), _old("old_high", 60.0)]


@pytest.fixture(scope="module")
def board(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]]]:
    home = tmp_path_factory.mktemp("board")
    recs = _records()
    for rec in recs:
        save_result({**rec, "schema_version": RESULT_SCHEMA_VERSION}, home / "results")
    render(home / "results", home / "LEADERBOARD.md", home / "index.html")
    return home, recs


@pytest.fixture(scope="module")
def page(board):
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=["--no-sandbox"]
        )
        pg = browser.new_page(viewport={"width": 1280, "height": 900})
        errors: list[str] = []
        pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.on("requestfailed", lambda r: errors.append(f"failed {r.url}"))
        pg.goto((board[0] / "index.html").as_uri())
        pg.wait_for_load_state("load")
        yield pg, errors
        browser.close()


def test_page_loads_without_errors_and_every_figure_shows(board, page) -> None:
    pg, errors = page
    imgs = pg.evaluate(
        "Array.from(document.images).map(i => [i.getAttribute('src'), i.complete, "
        "i.naturalWidth, i.naturalHeight])"
    )
    files = sorted(p.name for p in (board[0] / "plots").glob("*.svg"))
    assert sorted(Path(src).name for src, *_ in imgs) == files
    assert all(src.startswith("plots/") for src, *_ in imgs)  # relative, next to the page
    bad = [i for i in imgs if not (i[1] and i[2] > 0 and i[3] > 0)]
    assert not bad, bad
    kinds = {re.sub(r"^.*-(\w+)\.svg$", r"\1", f) for f in files}
    assert kinds == {"commit", "reliability"}
    assert len([f for f in files if "reliability" in f]) == len(REFS)  # the v3 group only
    assert pg.evaluate("document.querySelectorAll('img[src^=\"data:\"]').length") == 0
    assert errors == []


def test_viewport_and_no_markdown_left_in_the_text(page) -> None:
    pg, _ = page
    vp = pg.evaluate("document.querySelector('meta[name=viewport]').content")
    assert "width=device-width" in vp
    text = pg.evaluate("document.body.innerText")
    assert "`" not in text and "*(" not in text and ")*" not in text
    assert "Suite quick v3" in text  # the code spans' text stays
    assert pg.locator("h2 code").first.inner_text() == "quick"
    assert pg.locator("td em", has_text="(reference)").count() > 0
    pg.set_viewport_size({"width": 390, "height": 800})  # a phone: tables scroll, not the page
    try:
        assert pg.evaluate("document.documentElement.scrollWidth") <= 391
    finally:
        pg.set_viewport_size({"width": 1280, "height": 900})


def _column(pg, table_id: str, col: int) -> list[str]:
    return pg.evaluate(
        f"Array.from(document.querySelectorAll('#{table_id} + .scroll tbody tr'))"
        f".map(r => r.cells[{col}].textContent.trim())"
    )


def _num(cell: str) -> float | None:
    m = re.match(r"-?\d+(\.\d+)?", cell)
    return float(m.group(0)) if m else None


def test_a_header_click_sorts_numerically_and_dashes_go_last(page) -> None:
    pg, _ = page
    tid = "quick-v3-33333333-overall"
    header = pg.locator(f"#{tid} + .scroll th")
    names = [h.strip() for h in header.all_inner_texts()]
    col = names.index("ECE")
    before = [(_column(pg, tid, 1)[i], c) for i, c in enumerate(_column(pg, tid, col))]
    button = header.nth(col).locator("button")
    button.click()
    after = list(zip(_column(pg, tid, 1), _column(pg, tid, col), strict=True))
    assert sorted(after) == sorted(before) and after != before
    nums = [_num(c) for _, c in after]
    k = sum(v is not None for v in nums)
    assert k >= 2 and nums[:k] == sorted(nums[:k]) and all(v is None for v in nums[k:])
    assert header.nth(col).get_attribute("aria-sort") == "ascending"
    button.focus()
    pg.keyboard.press("Enter")  # the keyboard sorts too: descending now
    desc = [_num(c) for c in _column(pg, tid, col)]
    assert desc[:k] == sorted(nums[:k], reverse=True)
    assert header.nth(col).get_attribute("aria-sort") == "descending"
    # a CI cell sorts by its mean
    col = names.index("commit score (95 % CI)")
    header.nth(col).locator("button").click()
    means = [_num(c) for c in _column(pg, tid, col)]
    assert means == sorted(means)  # every row has a commit score here


def _legend(path: Path) -> tuple[list[str], list[str]]:
    """Legend labels of an SVG figure and the stroke colour of each entry's line."""
    root = ET.parse(path).getroot()
    sheet = "".join(s.text or "" for s in root.iter(f"{SVG}style"))
    css = dict(re.findall(r"\.(s\d+)\{([^}]*)\}", sheet))
    legends = [g for g in root.iter(f"{SVG}g") if g.get("id", "").startswith("legend")]
    assert legends, f"{path.name} has no legend"
    labels = [t.text or "" for g in legends for t in g.iter(f"{SVG}text")]
    colours = []
    for g in legends:
        for line in g:
            if line.get("id", "").startswith("line2d"):
                path_el = line.find(f"{SVG}path")
                style = path_el.get("style") or css.get(path_el.get("class", ""), "")
                colours.append(re.search(r"stroke: (#[0-9a-f]{6})", style).group(1))
    return labels, colours


def test_every_figure_has_a_legend_and_each_row_its_own_colour(board) -> None:
    home, recs = board
    style = styles(recs)
    hexes = {n: "#" + "".join(f"{round(255 * v):02x}" for v in s[0][:3]) for n, s in style.items()}
    assert len(set(hexes.values())) == len(hexes)
    for svg in sorted((home / "plots").glob("*.svg")):
        labels, colours = _legend(svg)
        assert labels and len(colours) == len(labels), svg.name
        names = [lab.split(" (")[0] for lab in labels]
        rows = [(n, c) for n, c in zip(names, colours, strict=True) if n in hexes]
        assert len(rows) >= 2, svg.name
        assert all(hexes[n] == c for n, c in rows), (svg.name, rows)
        if "reliability" in svg.name:
            assert labels[0] == "perfect calibration"
            assert {n for n, _ in rows} == {"early_bird", "steady"}  # no_diagram has none
            assert any(re.search(r"ECE 0\.\d{3}", lab) for lab in labels)


def test_ece_column_shows_dash_for_records_without_the_diagram(board) -> None:
    text = (board[0] / "LEADERBOARD.md").read_text(encoding="utf-8")
    v3 = text[text.index("## Suite `quick` v3") :]
    block = v3[v3.index("### Task `sort_bins`: offline") :].split("\n\n")[1]
    header, _, *lines = block.splitlines()
    i = [h.strip() for h in header.split("|")].index("ECE")
    cell = {r.split("|")[1].strip(): r.split("|")[i].strip() for r in lines}
    assert cell["no_diagram"] == "–" and cell["ppo_run"] == "–"
    assert float(cell["early_bird"]) == pytest.approx(_reliability(3.0, 0)["ece"], abs=5e-4)
    assert float(cell["steady"]) == pytest.approx(_reliability(1.0, 1)["ece"], abs=5e-4)
    assert float(cell["steady"]) < 0.03 < float(cell["early_bird"])  # calibrated vs over-sure
    assert "![Task sort_bins: reliability diagram](plots/quick-v3-" in v3
