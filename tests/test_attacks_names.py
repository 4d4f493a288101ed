"""Attacks on the board through a submission's name: impersonating a built-in with look-alike
or reordered characters, and defacing the Markdown board and the MkDocs site built from it
with a name that holds a tag and a line break."""

from __future__ import annotations

import copy
import subprocess
import sys
from pathlib import Path

import pytest
from test_board import _pair

from leaderboard.execution.entries import check_submission_name, name_key
from leaderboard.publish.board import render_markdown
from leaderboard.trust.names import clean_name, md_text, terminal_text

CHROMIUM = Path("/usr/bin/chromium")
MKDOCS = Path(sys.executable).with_name("mkdocs")
HOSTILE = "evil<img src=x onerror=\"document.body.setAttribute('data-pwned','1')\">\n# Owned | x"


@pytest.mark.parametrize(
    "name",
    [
        "\u0440ft",
        "PF\u0422",
        "\u202etfp",
        "p\u200bft",
        "pft\ufe0f",
        "ｐｆｔ",
        "n\u0435arest_direction",
    ],
)
def test_look_alike_and_hidden_character_names_of_a_builtin_are_refused(name: str) -> None:
    """Cyrillic р/Т/е, a right-to-left override, a zero-width space, a variation selector and
    fullwidth letters: every one is refused (as a built-in's name or for its characters)."""
    with pytest.raises(ValueError, match=r"reserved|control, format or bidi"):
        check_submission_name(name, "sub.py:make")


def test_names_are_normalised_and_compared_on_their_skeleton() -> None:
    assert check_submission_name("  Mein Prädiktor ", "sub.py:make") == "Mein Prädiktor"
    assert name_key("ｍｙ-PFT") == name_key("my_pft") == name_key("MY P.F.T")
    assert name_key("\u0440ft") == name_key("pft")
    with pytest.raises(ValueError, match="control, format or bidi"):
        clean_name("a\nb")
    rec = {"name": "my-pft", "predictor": {"target": "other.py:make"}}
    with pytest.raises(ValueError, match="already on the board"):
        check_submission_name("my-\u0440ft", "sub.py:make", [rec])


def test_user_text_is_escaped_for_markdown() -> None:
    text = md_text(HOSTILE)
    assert "\n" not in text and "<" not in text and "|" not in text
    board = _hostile_board()
    assert "<img" not in board and "<script" not in board
    assert "\n# Owned" not in board
    assert not any(line.startswith("# Owned") for line in board.splitlines())


def _hostile_board() -> str:
    recs = copy.deepcopy(_pair())
    recs[0]["name"] = HOSTILE
    return render_markdown(recs, [f"bad<script>{HOSTILE}"])


@pytest.mark.slow
@pytest.mark.skipif(not CHROMIUM.exists(), reason=f"no system chromium at {CHROMIUM}")
def test_the_mkdocs_site_runs_no_script_and_keeps_its_rows(tmp_path: Path) -> None:
    """The board page with the hostile name, built by ``mkdocs build --strict`` with the
    project's theme and Markdown extensions (``mkdocs.yml``): headless Chromium finds no
    attribute the name's script would set, no ``<img>`` from it, and both rows in the overall
    table."""
    sync_api = pytest.importorskip("playwright.sync_api")
    docs = tmp_path / "docs"
    docs.mkdir()
    (docs / "index.md").write_text(_hostile_board())
    (tmp_path / "mkdocs.yml").write_text(
        "site_name: board\nstrict: true\ntheme:\n  name: material\n  font: false\n"
        "markdown_extensions:\n  - admonition\n  - attr_list\n  - md_in_html\n  - tables\n"
        "  - toc:\n      permalink: true\n  - pymdownx.superfences\n"
    )
    run = subprocess.run(
        [str(MKDOCS), "build", "--strict", "-q"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    with sync_api.sync_playwright() as pw:
        browser = pw.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=["--no-sandbox"]
        )
        pg = browser.new_page()
        pg.goto((tmp_path / "site" / "index.html").as_uri())
        pg.wait_for_load_state("load")
        pg.wait_for_timeout(300)
        pwned = pg.evaluate("document.body.getAttribute('data-pwned')")
        imgs = pg.evaluate("document.querySelectorAll('img[onerror]').length")
        rows = pg.evaluate("document.querySelector('table').tBodies[0].rows.length")
        names = pg.evaluate(
            "Array.from(document.querySelector('table').tBodies[0].rows)"
            ".map(r => r.cells[1].textContent)"
        )
        browser.close()
    assert pwned is None and imgs == 0
    assert rows >= 2 and any("evil<img" in n for n in names), names


def test_terminal_text_escapes_every_hidden_character() -> None:
    text = "a\x1b[31mb\r\nc\x07\td\u202ee\x9b ok é 日本"
    assert terminal_text(text) == "a\\x1b[31mb\\r\nc\\x07\td\\u202ee\\x9b ok é 日本"


def test_a_failure_message_cannot_drive_the_operators_terminal() -> None:
    """`validate` of a submission whose ``fit`` raises with escape sequences, a carriage return,
    a bell and a bidi override: the operator's terminal gets them as visible escapes."""
    target = f"{Path(__file__).parent / 'fixtures' / 'attacks' / 'terminal_escape.py'}:make"
    cli = Path(sys.executable).with_name("reach-leaderboard")
    out = subprocess.run([str(cli), "validate", target], capture_output=True, timeout=300)
    shown = out.stdout + out.stderr
    assert out.returncode == 1 and b"[fit]" in shown, shown[-2000:]
    for raw in (b"\x1b", b"\r", b"\x07", "\u202e".encode()):
        assert raw not in shown, (raw, shown[-2000:])
    assert b"\\x1b[2J" in shown
