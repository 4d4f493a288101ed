"""The recorded suite: refused with the fetch command until the files are fetched, then a
leave-people-out task per public dataset scored offline (on fake files in each format)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from leaderboard.cli.board import main as board_main
from leaderboard.execution.entries import builtin_entries
from leaderboard.execution.runner import run_suite
from leaderboard.protocol.data import prepare_task
from leaderboard.protocol.suites import RECORDED, get_suite
from tests.test_datasets import data_home, fake_kinect, pin, place, roag_csv

__all__ = ["data_home"]  # the autouse fixture: own data folder, no network


def test_recorded_suite_is_refused_until_fetched(capsys) -> None:
    assert get_suite("recorded") is RECORDED
    assert board_main(["run", "--suite", "recorded", "--predictors", "random"]) == 2
    err = capsys.readouterr().err
    assert "reach-envs fetch kinect_intent" in err and "--from PATH" in err


def _fake_roag_seven(tmp_path: Path) -> bytes:
    import zipfile

    path = tmp_path / "roag7.zip"
    with zipfile.ZipFile(path, "w") as zf:
        for p in range(1, 8):
            text = roag_csv([1, 2, 3, 1, 2, 3], goals=p == 1)  # as the real files: p01 only
            zf.writestr(f"all/p{p:02d}_h_complete_data.csv", text)
    return path.read_bytes()


def test_recorded_suite_scores_new_people_on_the_fakes(tmp_path, monkeypatch) -> None:
    kin, roag = fake_kinect(tmp_path), _fake_roag_seven(tmp_path)
    pin(monkeypatch, "kinect_intent", kin)
    pin(monkeypatch, "roag", roag)
    place(kin, "kinect_intent")
    place(roag, "roag")
    kt, rt = RECORDED.tasks
    held = []
    for task, n_new in ((kt, 1), (kt, 1), (rt, 2)):
        d = prepare_task(task, len(held) % 2)
        new = {tr.subject for tr, s in zip(d.test, d.person_seen, strict=True) if not s}
        seen = {tr.subject for tr, s in zip(d.test, d.person_seen, strict=True) if s}
        assert len(new) == n_new and new.isdisjoint(d.train.subjects) and len(d.val) == 0
        assert seen and seen <= set(d.train.subjects)  # the seen column: their other reaches
        held.append(new)
    assert held[0] != held[1]  # each Kinect actor is the new person of one seed
    recs = run_suite(builtin_entries(["nearest_direction", "random"]), RECORDED, progress=False)
    by = {r["name"]: r for r in recs}
    assert all(r["status"] == "ok" for r in recs), [r["failures"] for r in recs]
    for r in recs:  # offline only: ranked by early accuracy
        assert r["overall"]["score_name"] == "early_accuracy"
        assert r["overall"]["commit_score"] is None
    k = by["random"]["tasks"][rt.name]["n_targets"]
    assert by["random"]["tasks"][rt.name]["primary"]["mean"] == pytest.approx(100.0 / k)
    nd = by["nearest_direction"]["tasks"][rt.name]["primary"]["mean"]
    assert nd > 100.0 / k + 20.0 and np.isfinite(nd)


@pytest.mark.parametrize("name", ["kinect_intent", "roag"])
def test_realism_report_on_the_public_formats(tmp_path, monkeypatch, capsys, name) -> None:
    import json

    from leaderboard.cli.envs import main as envs_main

    data = fake_kinect(tmp_path) if name == "kinect_intent" else _fake_roag_seven(tmp_path)
    pin(monkeypatch, name, data)
    place(data, name)
    out = tmp_path / "out"
    argv = [
        "realism",
        "--dataset",
        name,
        "--out",
        str(out),
        "--predictors",
        "nearest_direction",
        "--folds",
        "2",
        "--n-boot",
        "50",
        "--no-progress",
    ]
    assert envs_main(argv) == 0
    synth, rec = json.loads((out / "realism.json").read_text())
    people = 2 if name == "kinect_intent" else 7
    assert synth["measures"]["n_people"] == rec["measures"]["n_people"] == people
    assert rec["measures"]["n_reaches"] == (30 if name == "kinect_intent" else 42)
    assert (out / "realism.png").stat().st_size > 0 and "recorded" in capsys.readouterr().out
