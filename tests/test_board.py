"""The board: ranked by the commit score, reference rows, tuned rules, policy rows, records of
older suite versions, one plot per task. Records are built by hand from the record-building
code (`OnlineResult`, `overall_score`), so no predictor runs."""

from __future__ import annotations

import copy
import functools
import html
import re
from typing import Any

import numpy as np
import pytest

from baselines.commit_rules import CommitRule
from human_models.fileio import to_jsonable
from leaderboard.protocol.commit_score import (
    COMMIT_DOC,
    Episode,
    OnlineResult,
    overall_commit_score,
)
from leaderboard.protocol.results import overall_score
from leaderboard.protocol.scoring import front_auc
from leaderboard.protocol.suites import PRIMARY_DOC, PRIMARY_SCORE
from leaderboard.protocol.task_results import FrontPoint
from leaderboard.publish.board import render_html, render_markdown, tables
from leaderboard.publish.board_tables import COMMIT_HEADER, DASH, NEVER_COMMIT, ORACLE_COMMIT

N = 8  # reaches (and episodes) per task
REFS = {"sort_bins": (-1.0, 1.5), "handover": (-0.5, 1.0)}  # (R_none, R_oracle) per task


def _rules(*rules: CommitRule) -> list[dict[str, Any]]:
    return [
        {
            "seed": s,
            **r.to_dict(),
            "describe": r.describe(),
            "replay_return": 0.5,
            "val_return": 0.5,
            "candidates": [],
        }
        for s, r in enumerate(rules)
    ]


def _online(task: str, reward: float, policy: str, rules: list[dict]) -> dict[str, Any]:
    """An online block whose mean return is `reward` on the task's paired episodes (two
    seeds)."""
    r_none, r_oracle = REFS[task]
    eps = [
        Episode(
            reach=i,
            seed=i % 2,
            env_seed=i,
            correct=float(i % 4 != 0),
            conflict=0.0,
            committed=1.0,
            decision_time_s=0.4,
            decision_fraction=0.3 + 0.02 * i,
            reward=reward + 0.01 * (i - N / 2),
            ti=50.0,
            recommits=0.0,
            r_none=r_none,
            r_oracle=r_oracle,
        )
        for i in range(N)
    ]
    return OnlineResult.of(eps, policy, rules).as_dict()


def _block(task: str, early: float, reward: float | None, rules: list[dict]) -> dict[str, Any]:
    """A scored task block: early accuracy `early` on new people, the online part at `reward`
    (None: no online part)."""
    ci = {"mean": early, "ci": [early - 5, early + 5]}
    front = [FrontPoint(0.0, 25.0, 0.0, 0.0), FrontPoint(0.8, early, 0.5, 0.6)]
    return {
        "status": "ok",
        "task": task,
        "layout": task,
        "n_targets": 4,
        "n_reaches": N,
        "primary": {"name": PRIMARY_SCORE, "doc": PRIMARY_DOC, **ci},
        "primary_seen_people": {"mean": early + 1, "ci": [early - 4, early + 6]},
        "m1": ci,
        "m2": ci,
        "m4": {k: ci for k in ("20%", "40%", "60%", "80%")},
        "nll": ci,
        "brier": ci,
        "latency_ms": {"median": 0.1, "p95": 0.2, "flag": False},
        "curve_grid": [0.0, 0.5, 1.0],
        "curve_time": [25.0, early, 100.0],
        "front_offline": [p.as_dict() for p in front],
        "front_auc": front_auc(front),
        "per_reach": {
            "seed": [i % 2 for i in range(N)],
            "primary": [early] * N,
            "m1": [early] * N,
            "seen": [True] * N,
            "target": [i % 4 for i in range(N)],
            "person_seen": [i >= N // 2 for i in range(N)],
        },
        "online": None
        if reward is None
        else _online(task, reward, "baselines.wrappers.ThresholdCommit", rules),
    }


def _record(
    name: str,
    blocks: dict[str, dict],
    *,
    version: str = "3",
    kind: str = "builtin",
    overall: dict | None = None,
) -> dict[str, Any]:
    blocks = to_jsonable(blocks, digits=5)
    if overall is None:
        overall = overall_score(list(blocks.values()))
    return to_jsonable(
        {
            "schema": "reach-envs/leaderboard-result",
            "name": name,
            "predictor": {"kind": kind, "target": f"builtin:{name}", "reference": None},
            "suite": {"name": "quick", "version": version, "hash": version * 16},
            "status": "ok",
            "created_utc": "2026-01-01T00:00:00+00:00",
            "sealed": False,
            "isolation": {"netns": True},
            "primary_score": COMMIT_DOC if version == "3" else PRIMARY_DOC,
            "task_order": list(blocks),
            "tasks": blocks,
            "overall": {"n_tasks": len(blocks), "complete": True, **overall},
        }
    )


ONCE, LATE = CommitRule(0.7, 3, None), CommitRule(0.95, 10, 0.25)


def _pair() -> list[dict]:
    """`early_bird`: high early accuracy, low commit score; `steady`: the reverse (a fresh
    copy)."""
    return list(copy.deepcopy(_built_pair()))


@functools.cache
def _built_pair() -> tuple[dict, dict]:
    early = _record("early_bird", {t: _block(t, 90.0, -1.3, _rules(ONCE, ONCE)) for t in REFS})
    steady = _record("steady", {t: _block(t, 40.0, 0.9, _rules(ONCE, LATE)) for t in REFS})
    return (early, steady)


def _table(recs: list[dict], title: str) -> tuple[list[str], list[list[str]]]:
    for t, header, rows in tables(recs):
        if t == title:
            return header, rows
    raise AssertionError(f"no table {title!r}")


def _cell(header: list[str], row: list[str], col: str) -> str:
    return row[header.index(col)]


def test_rank_is_by_commit_score_not_early_accuracy() -> None:
    early, steady = _pair()
    assert (
        early["overall"]["early_accuracy"]["score"] > steady["overall"]["early_accuracy"]["score"]
    )
    assert steady["overall"]["score"] > early["overall"]["score"]
    header, rows = _table([early, steady], "Overall")
    ranked = [r for r in rows if r[0] != "ref"]
    assert [r[1] for r in ranked] == ["steady", "early_bird"] and ranked[0][0] == "1"
    score = steady["overall"]["score"]
    assert _cell(header, ranked[0], "commit score (95 % CI)").startswith(f"{score:.1f} [")
    assert _cell(header, ranked[1], "early acc. new people % (95 % CI)").startswith("90.0 [")
    text = render_markdown([early, steady], [])
    assert "100·(R − R_none)/(R_oracle − R_none)" in text
    assert text.index("| steady") < text.index("| early_bird")


def test_never_commit_reference_row_is_zero_and_shows_the_reference_returns() -> None:
    recs = _pair()
    header, rows = _table(recs, "Overall")
    names = [r[1] for r in rows]
    never, oracle = rows[names.index(NEVER_COMMIT)], rows[names.index(ORACLE_COMMIT)]
    assert never[0] == oracle[0] == "ref"
    assert never[2:5] == ["0.0", "0.0", "0.0"] and oracle[2:5] == ["100.0", "100.0", "100.0"]
    # early_bird returns less than never committing: it ranks below the reference row
    assert names.index("steady") < names.index(NEVER_COMMIT) < names.index("early_bird")
    for task, (r_none, r_oracle) in REFS.items():
        header, rows = _table(recs, f"Task `{task}`: online")
        by = {r[0]: r for r in rows}
        assert _cell(header, by[NEVER_COMMIT], "reward") == f"{r_none:.2f}"
        assert _cell(header, by[ORACLE_COMMIT], "reward") == f"{r_oracle:.2f}"
        assert _cell(header, by[NEVER_COMMIT], "commit score (95 % CI)") == "0.0"


def test_task_tables_name_each_predictors_tuned_rule() -> None:
    for task in REFS:
        header, rows = _table(_pair(), f"Task `{task}`: online")
        by = {r[0]: _cell(header, r, "tuned rule") for r in rows}
        assert by["early_bird"] == ONCE.describe() == "p≥0.70, ≥3 frames, once"
        assert by["steady"] == f"seed 0: {ONCE.describe()}; seed 1: {LATE.describe()}"
        assert all(len(r) == len(COMMIT_HEADER) for r in rows)
        ci = _cell(header, next(r for r in rows if r[0] == "steady"), "correct %")
        assert ci.startswith("75 [")  # 6 of 8 episodes correct, with a CI


def _policy() -> dict[str, Any]:
    return copy.deepcopy(_built_policy())


@functools.cache
def _built_policy() -> dict[str, Any]:
    blocks = {
        t: {
            "status": "ok",
            "kind": "policy",
            "task": t,
            "layout": t,
            "online": _online(t, 1.2, "rl:ppo", []),
        }
        for t in REFS
    }
    commit = overall_commit_score(list(to_jsonable(blocks, digits=5).values()))
    overall = {
        "score": commit["score"],
        "ci": commit["ci"],
        "score_name": "commit_score",
        "commit_score": commit,
        "early_accuracy": None,
    }
    return _record("ppo_run", blocks, kind="policy", overall=overall)


def test_policy_rows_rank_by_commit_score_with_dashes_offline() -> None:
    recs = [*_pair(), _policy()]
    header, rows = _table(recs, "Overall")
    top = rows[0]
    assert top[:2] == ["1", "ppo_run"] and top[2] != DASH
    for col in ("early acc. new people % (95 % CI)", "front AUC %", "M1 %", "NLL"):
        assert _cell(header, top, col) == DASH
    header, rows = _table(recs, "Task `handover`: offline")
    row = next(r for r in rows if r[0] == "ppo_run")
    assert set(row[1:-1]) == {DASH}
    header, rows = _table(recs, "Task `handover`: online")
    row = next(r for r in rows if r[0] == "ppo_run")
    assert _cell(header, row, "commit score (95 % CI)") != DASH
    assert _cell(header, row, "tuned rule") == "policy rl:ppo"
    assert "ppo_run" in render_html(recs, [], plots=False)


def _old(name: str, score: float) -> dict[str, Any]:
    """A suite version 2 record: no commit score, an operating point, no front AUC."""
    op = {k: {"mean": 50.0, "ci": [40.0, 60.0]} for k in ("correct", "conflict", "committed")}
    op.update(
        reward={"mean": 0.1, "ci": [0.0, 0.2]},
        threshold=0.8,
        decision_fraction={"mean": 0.4, "ci": [0.3, 0.5]},
    )
    blocks = {}
    for t in REFS:
        b = _block(t, score, None, [])
        for k in ("front_auc", "primary_seen_people"):
            b.pop(k)
        b["online"] = {"policy": "ThresholdCommit", "front": [op], "operating_point": op}
        blocks[t] = b
    ov = {"score": score, "ci": [score - 3, score + 3]}
    return _record(name, blocks, version="2", overall=ov)


def test_old_format_records_render_in_their_own_table() -> None:
    recs = [*_pair(), _old("old_low", 30.0), _old("old_high", 60.0)]
    text = render_markdown(recs, [])
    assert text.count("## Suite `quick`") == 2
    i2, i3 = text.index("## Suite `quick` v2"), text.index("## Suite `quick` v3")
    old, new = (text[i2:i3], text[i3:]) if i2 < i3 else (text[i2:], text[i3:i2])
    assert "old_high" in old and "old_high" not in new and "steady" not in old
    assert NEVER_COMMIT not in old and NEVER_COMMIT in new
    old_recs = recs[2:]
    header, rows = _table(old_recs, "Overall")
    assert [r[:2] for r in rows] == [["1", "old_high"], ["2", "old_low"]]
    assert _cell(header, rows[0], "score (95 % CI)") == "60.0 [57.0, 63.0]"
    assert _cell(header, rows[0], "early acc. % (95 % CI)") == "60.0 [57.0, 63.0]"
    assert _cell(header, rows[0], "front AUC %") == DASH
    header, rows = _table(old_recs, "Task `sort_bins`: online")
    assert _cell(header, rows[0], "tuned rule") == "p≥0.80 (the suite's operating point)"
    assert _cell(header, rows[0], "commit score (95 % CI)") == DASH
    page = render_html(old_recs, [], plots=True)
    assert page.count("alt='Task sort_bins: online accuracy against decision time'") == 1
    assert "old_high, old_low" in page  # the legend of the old records' plot
    assert "reliability diagram" not in page  # their records carry none


def test_html_has_one_plot_per_task_with_a_legend_entry_per_predictor() -> None:
    recs = [*_pair(), _policy()]
    page = render_html(recs, [], plots=True)
    imgs = [(src, alt) for alt, src in re.findall(r"<img alt='([^']*)' src='plots/([^']*)'", page)]
    assert [alt for _, alt in imgs] == [
        f"Task {t}: online accuracy against decision time" for t in REFS
    ]
    assert [src for src, _ in imgs] == [f"quick-v3-33333333-{t}-commit.svg" for t in REFS]
    captions = [html.unescape(c) for c in re.findall(r"<figcaption>(.*?)</figcaption>", page)]
    legend_of = [c.split("Legend: ")[1].split(", ") for c in captions]
    assert legend_of == [["ppo_run", "steady", "early_bird"]] * len(REFS)


def test_commit_figure_legend_and_distinct_styles() -> None:
    from leaderboard.publish.plots import commit_figure, row_style, row_styles

    recs = [*_pair(), _policy()]
    style = row_styles([r["name"] for r in recs] + ["silent"])
    rows = [(r["name"], r["tasks"]["sort_bins"], style[r["name"]]) for r in recs]
    rows.append(("silent", {**recs[0]["tasks"]["sort_bins"], "online": {}}, style["silent"]))
    fig, labels = commit_figure("sort_bins", rows)
    try:
        texts = [t.get_text() for t in fig.legends[0].get_texts()]
        assert texts == labels == ["early_bird", "steady", "ppo_run", "silent (no online commit)"]
        # the tuned points: one error bar per row with an online point, at its mean
        ax = fig.axes[0]
        assert len(ax.containers) == 3
        x = ax.containers[1].lines[0].get_xdata()[0]
        frac = recs[1]["tasks"]["sort_bins"]["online"]["decision_fraction"]["mean"]
        assert x == pytest.approx(100 * frac)
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
    styles = [row_style(i) for i in range(420)]
    assert len(set(styles)) == 420 and len({c for c, _ in styles[:60]}) == 60
    assert np.all(np.isfinite([c for c, _ in styles[:60]]))
    # a fixed slot per built-in name, whoever else is on the board
    fixed = ["pft", "gmm", "oracle", "random"]
    a, b = row_styles(["random", "zeta", "pft"], fixed), row_styles(["alpha", "random"], fixed)
    assert a["random"] == b["random"] == row_style(3) and a["pft"] == row_style(0)
    assert a["zeta"] == row_style(4) and b["alpha"] == row_style(4)
