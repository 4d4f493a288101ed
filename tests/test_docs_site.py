"""The documentation site: the strict build, and the generators of its pages (docs/hooks/)."""

from __future__ import annotations

import os
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
HOOKS = ROOT / "docs" / "hooks"
MKDOCS = Path(sys.executable).with_name("mkdocs")
sys.path.insert(0, str(HOOKS))

import api_pages  # noqa: E402  (the hook's modules, as MkDocs loads them)
import docstring_sections as ds  # noqa: E402
import env_pages  # noqa: E402
import maths  # noqa: E402
import predictor_pages as pp  # noqa: E402
import reach_docs  # noqa: E402

pytestmark = pytest.mark.slow  # builds the site and opens it in Chromium

# -- the docstring parser -----------------------------------------------------------------------

DOC = """Summary line.

    ## Observation Space
    ``Dict`` of
    float32 values:
      - ``hand`` (W, 3): the last W hand
        positions, oldest first.
      - ``robot_q`` (7,), ``robot_qd`` (7,): joint positions and velocities.
      - a bullet without a name.
    Text after the list.

    ## Custom Section
    Anything.

    ## Version History
    - v0: initial release.
    """


def test_sections_split_headings_intro_items_and_outro():
    secs = ds.sections(DOC)
    assert list(secs) == ["", "Observation Space", "Custom Section", "Version History"]
    obs = secs["Observation Space"]
    assert obs.intro == "``Dict`` of\nfloat32 values:"
    assert obs.outro == "Text after the list."
    assert [i.names for i in obs.items] == [("hand",), ("robot_q", "robot_qd"), ()]
    assert obs.items[0] == ds.Item(("hand",), ("W, 3",), "the last W hand positions, oldest first.")
    assert obs.items[1].parens == ("7,", "7,")
    assert obs.items[2].description == "a bullet without a name."
    assert secs["Custom Section"].body == "Anything."
    assert secs["Version History"].items[0] == ds.Item((), (), "v0: initial release.")


@pytest.mark.parametrize(
    ("text", "names", "parens", "description"),
    [
        ("``k`` (K+1,): one-hot.", ("k",), ("K+1,",), "one-hot."),
        ("`a`: plain.", ("a",), ("",), "plain."),
        ("``a`` (f(x), y) and ``b``: nested.", ("a", "b"), ("f(x), y", ""), "nested."),
        ("``x`` (1.0): w: with a colon.", ("x",), ("1.0",), "w: with a colon."),
        ("no code: kept whole", (), (), "no code: kept whole"),
    ],
)
def test_parse_item(text, names, parens, description):
    assert ds.parse_item(text) == ds.Item(names, parens, description)


def test_cell_is_one_line_with_escaped_pipes():
    assert ds.cell("a |b|\n  c") == "a \\|b\\| c"


def test_env_docstring_documents_every_observation_key_and_reward_term():
    """The tables are parsed from the env docstring: it names exactly the env's observation keys
    and reward terms, with the code's default weights."""
    import gymnasium as gym

    import reach_envs  # noqa: F401
    from reach_envs.env import ReachEnv
    from reach_envs.task import DEFAULT_REWARD_WEIGHTS

    secs = ds.sections(ReachEnv.__doc__)
    documented = [n for i in secs["Observation Space"].items for n in i.names]
    env = gym.make("ReachEnvs/SortBins-v0")
    try:
        assert documented == list(env.unwrapped.dict_observation_space)
    finally:
        env.close()
    rewards = secs["Rewards"].items
    weights = {n: float(p) for i in rewards for n, p in zip(i.names, i.parens, strict=True)}
    assert weights == DEFAULT_REWARD_WEIGHTS


def test_env_page_shows_stale_docs_beside_the_env(tmp_path):
    """Titles in another case, a key the env lacks, a key and a term the docstring lacks, a new
    section and a missing GIF all still give a page that says so."""
    import gymnasium as gym

    import reach_envs  # noqa: F401
    from human_models.layouts import SCENES, get_layout

    doc = """Summary.

        ## observation space
          - ``hand`` (W, 3): hand.
          - ``gone`` (2,): removed from the env.
        ## REWARDS
          - ``correct`` (1.0): right.
          - ``bonus`` (2.0): not in the code.
        ## New Section
          - ``x`` (int): a new key.
        """
    scene = SCENES[0]
    facts = env_pages.EnvFacts(
        scene.env_id,
        get_layout(scene.layout),
        scene,
        gym.spec(scene.env_id),
        {"hand": ((10, 3), "float32"), "extra": ((1,), "float32")},
        31,
        5,
        120.0,
        "vicon120",
    )
    page = env_pages.env_page(facts, doc, {"correct": 1.0, "early": 0.5}, tmp_path)
    assert "| `hand` | `(W, 3)` | `(10, 3)` float32 | hand. |" in page
    assert "| `gone` | `(2,)` | absent in this scene | removed from the env. |" in page
    assert "| `extra` | not documented | `(1,)` float32 |  |" in page
    assert "| `bonus` | 2.0 | not a term | not in the code. |" in page
    assert "| `early` | not documented | `0.5` |  |" in page
    assert "## New Section" in page and "| `x` | int | a new key. |" in page
    assert f"No episode GIF yet: `reach-envs render {scene.env_id}" in page


# -- predictor pages ----------------------------------------------------------------------------


def test_attribute_docs_reads_combined_names_and_continuations():
    doc = """Options.

        Attributes:
            a, b: shared
                text.
            c: own.

        Notes:
            d: not an attribute.
        """
    assert pp.attribute_docs(doc) == {"a": "shared text.", "b": "shared text.", "c": "own."}


def test_related_results_puts_the_predictors_own_page_first(tmp_path):
    (tmp_path / "results_fst.md").write_text("# FST-Trans results\n")
    (tmp_path / "results_board.md").write_text("# Board\n\n`pft` and LTD-GCN beside it\n")
    (tmp_path / "results_other.md").write_text("# Other\n\npft without code\n")
    pages = pp.results_pages(tmp_path)
    assert [p.path for p in pp.related_results("fst_trans", "baselines.fst_trans", pages)] == [
        "results_fst.md"
    ]
    assert [p.path for p in pp.related_results("pft", "baselines.pft", pages)] == [
        "results_board.md"
    ]
    assert [p.path for p in pp.related_results("ltd_gcn", "m.ltd", pages)] == ["results_board.md"]


@dataclass(frozen=True)
class _ProbeConfig:
    """Options of the probe.

    Attributes:
        width_m: a width in metres.
    """

    width_m: float = 0.5


def test_a_newly_registered_predictor_gets_its_page(monkeypatch):
    from baselines.base import Predictor

    registry = sys.modules["baselines.registry"]

    class Probe(Predictor):
        """A probe predictor.

        It only exists in this test."""

        name = "docs_probe"
        config_cls = _ProbeConfig
        presets = {"tiny": {"width_m": 0.1}}  # noqa: RUF012

    monkeypatch.setitem(registry._CLASSES, "docs_probe", Probe)
    pages = pp.predictor_pages(ROOT / "docs")
    assert "[`docs_probe`](docs_probe.md)" in pages["predictors/index.md"]
    page = pages["predictors/docs_probe.md"]
    assert page.startswith("# `docs_probe`\n\nA probe predictor.\n")
    assert "| `width_m` | `float` | `0.5` | `0.1` | a width in metres. |" in page
    assert set(pages) == {"predictors/index.md"} | {
        f"predictors/{n}.md" for n in registry.available()
    }


# -- API pages and navigation -------------------------------------------------------------------


def test_public_modules_skip_private_names_and_folders_without_init(tmp_path):
    pkg = tmp_path / "pkg"
    for rel in ("__init__.py", "a.py", "_private.py", "sub/__init__.py", "sub/b.py", "loose/c.py"):
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text("")
    assert api_pages.public_modules(tmp_path, ("pkg",)) == ["pkg", "pkg.a", "pkg.sub", "pkg.sub.b"]
    with pytest.raises(FileNotFoundError, match="repository root"):
        api_pages.public_modules(tmp_path, ("missing",))


def test_link_modules_links_module_spans_outside_code_blocks_and_links():
    text = (
        "See `pkg.mod`, `pkg.mod.attr`, ``pkg.mod`` and [`pkg.mod`](x.md).\n"
        "```python\nimport pkg.mod  # `pkg.mod`\n```\nThen `pkg`.\n"
    )
    out = api_pages.link_modules(text, {"pkg", "pkg.mod"}, "envs/page.md")
    assert out == (
        "See [`pkg.mod`](../api/pkg.mod.md), `pkg.mod.attr`, ``pkg.mod`` and [`pkg.mod`](x.md).\n"
        "```python\nimport pkg.mod  # `pkg.mod`\n```\nThen [`pkg`](../api/pkg.md).\n"
    )
    assert api_pages.link_modules("`pkg`", {"pkg"}, "index.md") == "[`pkg`](api/pkg.md)"


def test_nav_expands_sections_and_patterns(tmp_path):
    (tmp_path / "results_b.md").write_text("# Bee\n")
    (tmp_path / "results_a.md").write_text("no heading\n")
    reach_docs._SECTIONS["sec/index.md"] = [{"One": "sec/one.md"}]
    try:
        nav = reach_docs._expand(
            [{"S": "sec/index.md"}, {"R": "results_*.md"}, {"H": "index.md"}], tmp_path
        )
    finally:
        del reach_docs._SECTIONS["sec/index.md"]
    assert nav == [
        {"S": ["sec/index.md", {"One": "sec/one.md"}]},
        {"R": [{"results_a": "results_a.md"}, {"Bee": "results_b.md"}]},
        {"H": "index.md"},
    ]
    with pytest.raises(ValueError, match="matches no file"):
        reach_docs._expand({"X": "none_*.md"}, tmp_path)


# -- hand-written pages -------------------------------------------------------------------------


def test_formats_page_lists_the_members_of_a_saved_dataset(tmp_path):
    from human_models.synthesis import synthesize

    text = (ROOT / "docs" / "formats.md").read_text()
    table = text.split("## The package's `.npz` files")[1].split("##")[0]
    listed = re.findall(r"^\| `(\w+)` \|", table, flags=re.M)
    path = synthesize("sort_bins", n_per_class=1, subjects=1, seed=0).save(tmp_path / "d.npz")
    with np.load(path) as npz:
        assert sorted(listed) == sorted(npz.files)


GETTING_STARTED = ROOT / "docs" / "getting_started.md"


@pytest.mark.parametrize(
    "code", re.findall(r"```python\n(.*?)```", GETTING_STARTED.read_text(), flags=re.S)
)
def test_getting_started_python_blocks_run(code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, str(GETTING_STARTED), "exec", dont_inherit=True), {"__name__": "__doc__"})


def test_readme_names_the_docs_build_command():
    assert "mkdocs build --strict" in (ROOT / "README.md").read_text()


# -- the build ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The site, built once with ``mkdocs build --strict`` (warnings are errors)."""
    site = tmp_path_factory.mktemp("docs") / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    run = subprocess.run(
        [str(MKDOCS), "build", "--strict", "--site-dir", str(site)],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert run.returncode == 0, run.stderr[-4000:]
    return site


def test_site_builds_strict_without_external_assets(site: Path) -> None:
    """Every generated page is there and no page loads anything from another host (no fonts,
    no analytics, the maths renderer served from the site)."""
    from baselines import available
    from human_models.layouts import SCENES

    pages = [f"envs/{s.layout}" for s in SCENES] + [f"predictors/{n}" for n in available()]
    pages += [f"api/{m}" for m in api_pages.public_modules(ROOT)]
    pages += [p.stem for p in (ROOT / "docs").glob("*.md") if p.stem != "index"]
    pages += [".", "changelog", "board/LEADERBOARD"]  # the home page is site/index.html
    missing = [p for p in pages if not (site / p / "index.html").is_file()]
    assert not missing
    external = re.compile(r"<(?:link|script|img)[^>]+(?:href|src)=\"(?:https?:)?//", re.I)
    offenders = [p for p in site.rglob("*.html") if external.search(p.read_text(errors="ignore"))]
    assert not offenders
    if maths.mathjax_root() is not None:
        assert (site / "assets" / "mathjax" / "tex-svg.js").stat().st_size > 1_000_000
    assert not (ROOT / "docs" / "assets" / "mathjax").exists()  # copied at build time only
    versioning = (site / "versioning" / "index.html").read_text()
    from leaderboard.protocol.suites import SUITES

    assert all(s.content_hash() in versioning for s in SUITES.values())
    gif = (site / "envs" / "handover" / "index.html").read_text()
    assert 'src="../handover.gif"' in gif and (site / "envs" / "handover.gif").is_file()


def test_one_small_episode_gif_per_scene():
    from human_models.layouts import SCENES

    gifs = {p.stem: p.stat().st_size for p in (ROOT / "docs" / "envs").glob("*.gif")}
    assert set(gifs) == {s.layout for s in SCENES}
    assert max(gifs.values()) < 300_000  # bytes: a few hundred KB at most
    for name in gifs:
        assert (ROOT / "docs" / "envs" / f"{name}.gif").read_bytes()[:6] in (b"GIF87a", b"GIF89a")


def test_docs_sources_hold_no_generated_page():
    """The hook refuses a source file at a generated path; none is checked in."""
    generated = ("envs/index.md", "predictors/index.md", "api/index.md", "changelog.md")
    assert not [g for g in generated if (ROOT / "docs" / g).exists()]


# -- the built pages in a browser ---------------------------------------------------------------

CHROMIUM = Path("/usr/bin/chromium")


@pytest.fixture(scope="module")
def browser():
    """The system chromium, headless (Playwright drives it; no browser download)."""
    if not CHROMIUM.exists():
        pytest.skip(f"no system chromium at {CHROMIUM} (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api")
    with sync_api.sync_playwright() as pw:
        chromium = pw.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=["--no-sandbox"]
        )
        yield chromium
        chromium.close()


def _open(browser, site: Path, page: str, typeset: bool = False):
    """A page of the built site (with `typeset`: once its maths is typeset); (page, its console
    errors and failed or outside requests)."""
    pg = browser.new_page(viewport={"width": 1280, "height": 900})
    errors: list[str] = []
    pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.on("requestfailed", lambda r: errors.append(f"failed {r.url}"))
    pg.on("request", lambda r: None if r.url.startswith("file:") else errors.append(r.url))
    pg.goto((site / page / "index.html").as_uri())
    pg.wait_for_load_state("load")
    if typeset:
        pg.wait_for_function("() => window.MathJax && MathJax.startup && MathJax.startup.promise")
        pg.evaluate("() => MathJax.startup.promise")
    return pg, errors


#: Each list item's first code span, in the docstring's order (document order).
ITEMS_JS = """sel => Array.from(document.querySelectorAll(sel)).map(li => {
    const c = li.querySelector('code'); return c ? c.textContent : ''; })"""


def test_env_api_page_lists_are_lists(browser, site: Path) -> None:
    """On the API page of `reach_envs.env` the class docstring's Observation Space, Rewards and
    Info items are list items (no run-on paragraph with literal " - "), in order."""
    from reach_envs.env import ReachEnv

    pg, errors = _open(browser, site, "api/reach_envs.env")
    try:
        items = pg.evaluate(ITEMS_JS, '[id="reach_envs.env.ReachEnv"] ~ .doc-contents li')
        secs = ds.sections(ReachEnv.__doc__)
        for title in ("Observation Space", "Rewards", "Info", "Arguments"):
            names = [i.names[0] for i in secs[title].items if i.names]
            assert names and all(n in items for n in names), (title, names, items)
        assert len(items) >= 23 + 11
        text = pg.evaluate("() => document.querySelector('.md-content').innerText")
        assert not re.search(r"\s- `?`?\w+`?`? \(", text)  # no bullet left as text
    finally:
        pg.close()
    assert errors == []


@pytest.mark.parametrize(("page", "formulas"), [("predictors/pft", 5), ("api/reach_envs.task", 5)])
def test_maths_is_typeset_offline(browser, site: Path, page: str, formulas: int) -> None:
    """Every maths span of the PFT page and of `reach_envs.task`'s API page is typeset by the
    site's own MathJax (an SVG each; no TeX source left; nothing loaded from another host)."""
    if maths.mathjax_root() is None:
        pytest.skip(f"the maths renderer is not installed: {maths.INSTALL}")
    pg, errors = _open(browser, site, page, typeset=True)
    try:
        spans = pg.evaluate(
            "() => Array.from(document.querySelectorAll('.arithmatex')).map(e => "
            "[!!e.querySelector('mjx-container svg'), e.innerText])"
        )
        assert len(spans) >= formulas and all(typeset for typeset, _ in spans), spans
        text = pg.evaluate("() => document.querySelector('.md-content').innerText")
        assert "^{" not in text and "\\(" not in text and "$" not in text
        src = pg.evaluate(
            "() => Array.from(document.scripts).map(s => s.src).filter(s => /mathjax/i.test(s))"
        )
        assert src and all(s.startswith("file:") for s in src)
    finally:
        pg.close()
    assert errors == []


def test_tables_keep_identifiers_whole_and_the_board_fits(browser, site: Path) -> None:
    """A code span in a table cell is never split over lines (``commitment``, not ``commitmen
    t``); the committed board's wide tables keep each row on one line, full width, scrolling."""
    pg, errors = _open(browser, site, "envs/handover")
    try:
        split = pg.evaluate(
            "() => Array.from(document.querySelectorAll('td code'))"
            ".filter(c => c.getClientRects().length > 1).map(c => c.textContent)"
        )
        assert split == []
    finally:
        pg.close()
    pg, errors2 = _open(browser, site, "board/LEADERBOARD")
    try:
        rows = pg.evaluate(
            "() => Array.from(document.querySelectorAll('table')).filter(t => "
            "t.querySelectorAll('th').length >= 9).map(t => [t.querySelectorAll('th').length, "
            "Math.max(...Array.from(t.querySelectorAll('tbody tr')).map(r => r.clientHeight)), "
            "parseFloat(getComputedStyle(t.querySelector('td')).lineHeight)])"
        )
        assert rows and all(height < 2 * line + 12 for _, height, line in rows), rows
        sidebars = pg.evaluate(
            "() => ['.md-sidebar--primary', '.md-sidebar--secondary'].map(s => "
            "document.querySelector(s)).filter(e => e && e.offsetParent !== null).length"
        )
        assert sidebars == 0
    finally:
        pg.close()
    assert errors == errors2 == []
