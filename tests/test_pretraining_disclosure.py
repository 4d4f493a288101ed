"""Disclosure of pre-training: a built-in's shipped weights say how many synthesized reaches of
which layouts and people they learned from (`Predictor.pretraining`); the scoring process asks
the built-in itself, writes it into the record and the board shows it in its "pre-trained on"
column; a submission cannot put a claim there."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import pytest

from baselines.popnet import shipped_path
from baselines.registry import make
from leaderboard.execution.entries import Entry, builtin_entries
from leaderboard.execution.predictor_cell import _sandbox_info
from leaderboard.execution.runner import close_warm, run_suite
from leaderboard.protocol.results import SuiteResult
from leaderboard.protocol.suites import get_suite
from leaderboard.protocol.task_results import FailedTask
from leaderboard.publish.board import tables
from leaderboard.publish.board_tables import DASH
from leaderboard.trust import wire
from leaderboard.trust.failures import SubmissionFailure
from leaderboard.trust.sandbox import FactorySpec

FIX = Path(__file__).parent / "fixtures" / "bad_predictors.py"
_spec = importlib.util.spec_from_file_location("bad_predictors_pretraining", FIX)
bad = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bad)  # type: ignore[union-attr]
CLAIM = {"reaches": 10**9, "sets": 1, "layouts": ["x"], "drawn_layouts": False}
COLUMN = "pre-trained on"
shipped = pytest.mark.skipif(not shipped_path().is_file(), reason="no shipped popnet checkpoint")


def _submission() -> Entry:
    return Entry("mine", FactorySpec("no_such_module_anywhere:make"), "submission")


def _overall(recs: list[dict[str, Any]]) -> dict[str, str]:
    """Row name -> its "pre-trained on" cell of the overall table."""
    _, header, rows = tables(recs)[0]
    return {row[1]: row[header.index(COLUMN)] for row in rows}


@shipped
def test_the_parent_asks_the_builtin_and_never_a_submission() -> None:
    task = get_suite("quick").task("sort_bins")
    popnet, nd = builtin_entries(["popnet", "nearest_direction"])
    info = make("popnet", preset="tiny").pretraining()
    assert info is not None and popnet.pretraining(task) == info.to_dict()
    assert nd.pretraining(task) is None
    assert _submission().pretraining(task) is None  # nothing of the submission is imported
    # the child's description keeps name, class, config and uses_label only
    assert "pretraining" not in wire.describe_fields({"name": "x", "pretraining": CLAIM})
    # whatever the sandbox reported, the parent writes the field
    sb = SimpleNamespace(info={"name": "mine", "pretraining": CLAIM}, isolation={})
    assert _sandbox_info(sb, _submission(), task)["pretraining"] is None  # type: ignore[arg-type]


def test_the_record_keeps_a_builtins_pretraining_and_drops_a_submissions_claim() -> None:
    failure = SubmissionFailure("timeout", "slow")
    block = FailedTask("handover", "handover", 0, failure, {"pretraining": CLAIM})
    suite = get_suite("quick")
    builtin = Entry("popnet", FactorySpec.builtin("popnet"), "builtin")
    rec = SuiteResult(builtin, suite, {"handover": block}).to_record()
    assert rec["pretraining"] == CLAIM
    assert SuiteResult(_submission(), suite, {"handover": block}).to_record()["pretraining"] is None
    none = FailedTask("handover", "handover", 0, failure, {"pretraining": None})
    assert SuiteResult(builtin, suite, {"handover": none}).to_record()["pretraining"] is None


@shipped
def test_a_run_records_popnets_pretraining_and_the_board_shows_it() -> None:
    try:
        entries = builtin_entries(["popnet", "nearest_direction"])
        recs = run_suite(entries, bad.tiny_suite(), progress=False)
    finally:
        close_warm()
    by = {r["name"]: r for r in recs}
    info = make("popnet", preset="tiny").pretraining()
    assert info is not None and by["popnet"]["pretraining"] == info.to_dict()
    assert by["nearest_direction"]["pretraining"] is None
    cells = _overall(recs)
    assert cells["popnet"].startswith(f"{info.reaches:,} synthesized reaches ({info.sets} sets)")
    assert "drawn copies of sort_bins" in cells["popnet"]
    assert "people: recorded population" in cells["popnet"]
    assert cells["nearest_direction"] == DASH  # a training-free predictor: empty
    claimed = {**by["nearest_direction"], "name": "mine", "pretraining": CLAIM}
    claimed["predictor"] = {**claimed["predictor"], "kind": "submission", "target": "m:f"}
    assert _overall([claimed])["mine"] == "not verified (not a built-in)"
