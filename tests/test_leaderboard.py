"""Leaderboard: suites as data, scoring of reference rows, the results store, render, CLI."""

from __future__ import annotations

import copy
import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from human_models.stats import bootstrap_ci
from leaderboard.cli.board import main
from leaderboard.execution.entries import Entry, builtin_entries
from leaderboard.execution.runner import close_warm, run_suite, run_task
from leaderboard.protocol.data import prepare_task
from leaderboard.protocol.store import (
    StoreWarning,
    canonical_json,
    content_hash,
    load_result,
    load_results,
    save_result,
    unsigned,
)
from leaderboard.protocol.suites import QUICK, STANDARD, SUITES, get_suite
from leaderboard.publish.board import render, render_markdown
from leaderboard.trust.sandbox import FactorySpec

FIX = Path(__file__).parent / "fixtures" / "bad_predictors.py"
_spec = importlib.util.spec_from_file_location("bad_predictors_lb", FIX)
bad = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bad)  # type: ignore[union-attr]
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module", autouse=True)
def _own_key(tmp_path_factory: pytest.TempPathFactory):
    """The module signs results with its own key file, never the user's."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("REACH_LEADERBOARD_KEY", str(tmp_path_factory.mktemp("key") / "k"))
        yield


@pytest.fixture(scope="module")
def results() -> list[dict]:
    """random, oracle and nearest_direction on the tiny suite (offline + one env episode)."""
    entries = builtin_entries(["random", "oracle", "nearest_direction"])
    recs = run_suite(entries, bad.tiny_suite(), progress=False)
    for r in recs:
        assert r["status"] == "ok", r["failures"]
    return recs


def test_reference_rows_bound_the_board(results: list[dict]) -> None:
    by = {r["name"]: r["tasks"]["tiny_bins"] for r in results}
    k = by["random"]["n_targets"]
    assert by["random"]["primary"]["mean"] == pytest.approx(100.0 / k)
    assert by["oracle"]["primary"]["mean"] == pytest.approx(100.0)
    assert by["random"]["primary"]["mean"] < by["nearest_direction"]["primary"]["mean"]
    # the oracle's tuned rule commits correctly at once in the env: commit score 100
    assert by["oracle"]["online"]["correct"]["mean"] == pytest.approx(100.0)
    assert by["oracle"]["online"]["score"]["mean"] == pytest.approx(100.0)
    # the offline front: the oracle is correct at every threshold, at the first frame
    assert all(row["accuracy"] == pytest.approx(100.0) for row in by["oracle"]["front_offline"])
    lo, hi = by["nearest_direction"]["primary"]["ci"]
    assert lo <= by["nearest_direction"]["primary"]["mean"] <= hi


def test_results_carry_suite_identity_and_config(results: list[dict]) -> None:
    suite = bad.tiny_suite()
    for r in results:
        assert r["suite"] == {"name": "tiny", "version": "test-1", "hash": suite.content_hash()}
        assert r["tasks"]["tiny_bins"]["predictor_info"]["config"] is not None
    # the tiny config of the built-ins is what the child built (recorded)
    nd = next(r for r in results if r["name"] == "nearest_direction")
    assert nd["tasks"]["tiny_bins"]["predictor_info"]["config"]["kappa"] == 20.0


def test_result_round_trip_and_no_overwrite(results: list[dict], tmp_path: Path) -> None:
    paths = [save_result(r, tmp_path) for r in results]
    assert len(set(paths)) == len(results)
    for r, p in zip(results, paths, strict=True):
        back = load_result(p)
        assert canonical_json(unsigned(back)) == canonical_json(r) and "signature" in back
        assert content_hash(r) in p.name
    before = paths[0].read_bytes()
    assert save_result(results[0], tmp_path) == paths[0]  # same content: same file, untouched
    assert paths[0].read_bytes() == before
    changed = copy.deepcopy(results[0])
    changed["name"] = "random again"
    p2 = save_result(changed, tmp_path)
    assert p2 != paths[0] and paths[0].read_bytes() == before
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".tmp")]


def test_save_refuses_foreign_records(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="schema"):
        save_result({"schema": "other"}, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_render_empty_full_and_corrupted(results: list[dict], tmp_path: Path) -> None:
    store = tmp_path / "results"
    md, ht, skipped = render(store, tmp_path / "L.md", tmp_path / "i.html")
    assert "No results yet" in md.read_text() and skipped == []
    for r in results:
        save_result(r, store)
    md, ht, skipped = render(store, tmp_path / "L.md", tmp_path / "i.html")
    text = md.read_text()
    assert "oracle *(upper bound)*" in text and "random *(chance)*" in text
    assert "tiny_bins" in text and "test-1" in text
    # ranked by the records' overall (commit) score, the never-commit reference row at 0
    ranked = sorted(results, key=lambda r: -r["overall"]["score"])
    rows = [ln for ln in text.splitlines() if ln.startswith("| ") and ln[2:3].isdigit()]
    assert [ln.split(" | ")[1].split(" *(")[0] for ln in rows[: len(ranked)]] == [
        r["name"] for r in ranked
    ]
    assert "| ref | never commit *(reference)* | 0.0 |" in text
    page = ht.read_text()
    assert page.count("<img alt='Task tiny_bins: online accuracy against decision time'") == 1
    # a corrupted file, a foreign JSON and a stray file are skipped with warnings
    (store / "broken.json").write_text('{"schema": "reach-envs/leader')
    (store / "foreign.json").write_text(json.dumps({"hello": 1}))
    (store / "notes.txt").write_text("hi")
    with pytest.warns(StoreWarning):
        md, ht, skipped = render(store, tmp_path / "L.md", tmp_path / "i.html")
    assert len(skipped) == 3
    assert md.read_text().count("| oracle") >= 1
    assert "broken.json" in md.read_text()


def test_suite_versions_are_never_mixed(results: list[dict]) -> None:
    other = copy.deepcopy(results[0])
    other["suite"]["hash"] = "0" * 16
    other["suite"]["version"] = "test-2"
    text = render_markdown([*results, other], [])
    assert text.count("## Suite `tiny`") == 2


def _submit_script(name: str, store: Path) -> str:
    return (
        "import importlib.util, sys\n"
        f"s = importlib.util.spec_from_file_location('bp', {str(FIX)!r})\n"
        "m = importlib.util.module_from_spec(s); s.loader.exec_module(m)\n"
        "from leaderboard.cli.board import submit\n"
        f"sys.exit(submit({str(FIX) + ':good'!r}, {name!r}, m.tiny_suite(),"
        f" results_dir={str(store)!r}, md_path={str(store.parent / (name + '.md'))!r},"
        f" html_path={str(store.parent / (name + '.html'))!r}, online=False, progress=False))\n"
    )


@pytest.mark.slow
def test_two_concurrent_submissions_both_land(tmp_path: Path) -> None:
    store = tmp_path / "results"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _submit_script(n, store)],
            cwd=ROOT,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for n in ("alpha", "beta")
    ]
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [o[1].decode()[-2000:] for o in outs]
    recs, skipped = load_results(store)
    assert sorted(r["name"] for r in recs) == ["alpha", "beta"] and skipped == []


def test_suites_are_frozen_data() -> None:
    assert set(SUITES) == {"quick", "standard", "recorded"}
    assert {t.layout for t in QUICK.tasks} == {
        "sort_bins",
        "grid_2x2",
        "grid_3x3",
        "hint_grid",
        "handover",
        "assembly",
    }
    assert QUICK.content_hash() == get_suite("quick").content_hash()
    assert QUICK.content_hash() != STANDARD.content_hash()
    with pytest.raises(ValueError, match="quick"):
        get_suite("quik")
    # deterministic task data, labels only in the parent
    a, b = prepare_task(bad.tiny_suite().tasks[0], 0), prepare_task(bad.tiny_suite().tasks[0], 0)
    assert a.test.equals(b.test) and a.train.equals(b.train) and a.val.equals(b.val)
    assert len(a.test) == 12 and int((~a.person_seen).sum()) == 6  # max_test caps each part
    new = {
        s for tr, seen in zip(a.test, a.person_seen, strict=True) if not seen for s in [tr.subject]
    }
    assert not new & set(a.train.subjects) and not new & set(a.val.subjects)
    assert not set(a.val.subjects) & set(a.train.subjects)


def test_hint_split_has_seen_and_unseen_targets() -> None:
    data = prepare_task(QUICK.task("hint_grid"), 0)
    assert data.seen.any() and (~data.seen).any()
    assert not set(data.test.targets[~data.seen]) & set(data.train.targets)


def test_bootstrap_ci_is_seeded_and_covers_mean() -> None:
    rng = np.random.default_rng(0)
    v = rng.normal(5.0, 1.0, 200)
    g = np.repeat([0, 1], 100)
    ci = bootstrap_ci(v, g)
    assert ci == bootstrap_ci(v, g)
    assert ci.lo < v.mean() < ci.hi and ci.hi - ci.lo < 1.0
    assert (bootstrap_ci(np.ones(10)).lo, bootstrap_ci(np.ones(10)).hi) == (1.0, 1.0)


def test_cli_render_and_validate(tmp_path: Path, capsys) -> None:
    (tmp_path / "r").mkdir()  # an empty results folder renders an empty board
    code = main(
        [
            "render",
            "--results",
            str(tmp_path / "r"),
            "--md",
            str(tmp_path / "L.md"),
            "--html",
            str(tmp_path / "i.html"),
            "--no-plots",
        ]
    )
    assert code == 0 and (tmp_path / "L.md").exists()
    assert main(["validate", f"{FIX}:good", "--timeout", "60"]) == 0
    assert main(["validate", f"{FIX}:unnormalized", "--timeout", "60"]) == 1
    assert "[invalid_belief]" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["run", "--suite", "nope"])


def test_unknown_builtin_is_a_value_error() -> None:
    with pytest.raises(ValueError, match="available"):
        builtin_entries(["no_such_predictor"])
    assert Entry("x", FactorySpec.builtin("pft")).reference is None
    assert Entry("o", FactorySpec.builtin("oracle")).reference == "upper bound"


def test_warm_sandbox_reuse_gives_the_same_scores() -> None:
    from leaderboard.execution.predictor_cell import _WARM

    task = bad.tiny_suite().tasks[0]
    (entry,) = builtin_entries(["nearest_direction"])
    try:
        a = run_task(entry, task, online=False)
        pid = _WARM["builtin"].pid
        b = run_task(entry, task, online=False)
        assert _WARM["builtin"].pid == pid  # the same child served both
    finally:
        close_warm()
    assert a.status == b.status == "ok"
    assert a.per_reach == b.per_reach and a.primary == b.primary


def test_data_option_adds_a_recorded_task(tmp_path: Path, capsys) -> None:
    """``--data PATH`` appends a task on the user's recorded dataset (layout fitted when not
    given), scored offline like any other; the suite version says so; a missing file is a clear
    error with exit code 2 and nothing written."""
    import argparse

    from human_models.synthesis import synthesize
    from leaderboard.cli.board import _suite
    from leaderboard.protocol.suites import Suite

    path = synthesize("grid_2x2", n_per_class=4, subjects=2, seed=3).save(tmp_path / "rec.npz")
    suite = _suite(argparse.Namespace(suite="quick", data=path, data_layout=None))
    assert suite.version == f"{QUICK.version}+data" and suite.tasks[:-1] == QUICK.tasks
    task = suite.tasks[-1]
    assert task.data == str(path) and task.online.n_episodes == 0
    only = Suite(suite.name, suite.version, (task,))
    recs = run_suite(builtin_entries(["oracle", "nearest_direction"]), only, progress=False)
    assert [r["status"] for r in recs] == ["ok", "ok"], [r["failures"] for r in recs]
    oracle, nd = (r["tasks"][task.name] for r in recs)
    assert oracle["layout"] == "grid_2x2" and oracle["n_reaches"] == 8  # half of 16 reaches
    assert oracle["primary"]["mean"] == 100.0
    assert 25.0 < nd["primary"]["mean"] <= 100.0

    store = tmp_path / "results"
    code = main(
        [
            "run",
            "--predictors",
            "oracle",
            "--data",
            str(tmp_path / "nope.npz"),
            "--results",
            str(store),
        ]
    )
    assert code == 2 and "no such file" in capsys.readouterr().err
    assert not store.exists()


def test_default_home_is_the_env_folder_or_the_working_directory(
    results: list[dict], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Results and the board go under ``$REACH_LEADERBOARD_HOME`` when set, else under
    ``./reach-leaderboard`` of the working directory, never into the package."""
    from leaderboard.protocol.store import default_home

    monkeypatch.delenv("REACH_LEADERBOARD_HOME", raising=False)
    monkeypatch.chdir(tmp_path)
    assert default_home() == tmp_path / "reach-leaderboard"
    monkeypatch.setenv("REACH_LEADERBOARD_HOME", str(tmp_path / "home"))
    assert default_home() == tmp_path / "home"
    path = save_result(results[0])
    assert path.parent == tmp_path / "home" / "results"
    md, ht, skipped = render(plots=False)
    assert (md, ht) == (tmp_path / "home" / "LEADERBOARD.md", tmp_path / "home" / "index.html")
    assert "random" in md.read_text() and skipped == []
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
