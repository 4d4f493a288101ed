"""Twins of the recorded datasets (`human_models.twin`, `leaderboard.protocol.twin`, ``reach-envs
twin``): the recording's people, targets and counts, its tracker fitted, the recorded task's
protocol, and the comparison with the recording. On the small fake files of the real formats."""

from __future__ import annotations

import dataclasses
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from human_models.datasets import load_dataset
from human_models.sensors import apply_sensor, get_sensor
from human_models.synthesis import synthesize
from human_models.twin import fit_sensor, jitter_m, make_twin
from leaderboard.cli.envs import main as envs_main
from leaderboard.protocol.data import prepare_task
from leaderboard.protocol.suites import RECORDED
from leaderboard.protocol.twin import NOT_RANKED, compare, twin_suite, write_twin
from tests.test_datasets import data_home, fake_kinect, pin, place

pytestmark = pytest.mark.slow  # a twin synthesized and scored

__all__ = ["data_home"]  # the autouse fixture: own data folder, no network


@pytest.fixture
def kinect(tmp_path, monkeypatch):
    data = fake_kinect(tmp_path)
    pin(monkeypatch, "kinect_intent", data)
    place(data, "kinect_intent")
    return load_dataset("kinect_intent")


def test_twin_has_the_recordings_people_targets_counts_and_rate(kinect) -> None:
    tw = make_twin(kinect, base_sensor="kinect30", seed=3)
    ds = tw.dataset
    assert Counter((tr.subject, tr.target) for tr in ds) == Counter(
        (tr.subject, tr.target) for tr in kinect
    )
    assert ds.layout is kinect.layout and tw.sensor.rate_hz == kinect.layout.rate_hz
    for tr in ds:
        assert tr.joints is None and tr.arm_angles is None  # hand only, as recorded
        np.testing.assert_allclose(np.diff(tr.t), 1.0 / kinect.layout.rate_hz)
    again = make_twin(kinect, base_sensor="kinect30", seed=3).dataset
    other = make_twin(kinect, base_sensor="kinect30", seed=4).dataset
    assert all(
        np.array_equal(a.hand, b.hand, equal_nan=True) for a, b in zip(ds, again, strict=True)
    )
    assert not np.allclose(ds[0].hand[-1], other[0].hand[-1])


def test_fitted_tracker_recovers_a_known_noise_and_dropouts() -> None:
    """A 'recording' made through a known tracker: the fit finds its noise and dropouts."""
    clean = synthesize("handover", 6, 3, None, seed=1, rate_hz=30.0)
    clean = type(clean)(
        [tr.replace(joints=None, arm_angles=None) for tr in clean], clean.layout, clean.meta
    )
    truth = dataclasses.replace(
        get_sensor("vicon120"), rate_hz=30.0, noise_std_m=0.004, dropout_rate=0.02
    )
    rng = np.random.default_rng(0)
    recorded = type(clean)([apply_sensor(tr, truth, rng) for tr in clean], clean.layout, clean.meta)
    twin = fit_sensor(recorded, clean, "vicon120")
    assert twin.sensor.noise_std_m == pytest.approx(0.004, rel=0.15)
    assert twin.sensor.dropout_rate == pytest.approx(0.02, rel=0.5)
    assert twin.jitter_m[1] == pytest.approx(jitter_m(recorded), rel=0.1)
    quiet = fit_sensor(clean, clean, "vicon120")  # no noise in the recording: none fitted
    assert quiet.sensor.noise_std_m < 2e-4 and quiet.sensor.dropout_rate == 0.0


def test_twin_task_holds_out_the_same_people_as_the_recorded_one(kinect, tmp_path) -> None:
    path = tmp_path / "twin.npz"
    write_twin("kinect_intent", path, seed=0)
    suite = twin_suite({"kinect_intent": path})
    (task,) = suite.tasks
    rec_task = RECORDED.tasks[0]
    assert task.split == rec_task.split and task.seeds == rec_task.seeds
    for seed in task.seeds:
        t, r = prepare_task(task, seed), prepare_task(rec_task, seed)
        assert sorted(set(t.train.subjects)) == sorted(set(r.train.subjects))
        new_t = sorted({tr.subject for tr, s in zip(t.test, t.person_seen, strict=True) if not s})
        new_r = sorted({tr.subject for tr, s in zip(r.test, r.person_seen, strict=True) if not s})
        assert new_t == new_r and len(t.test) == len(r.test)
    path.write_bytes(path.read_bytes() + b"x")  # a twin edited after the suite was built
    with pytest.raises(ValueError, match="changed after the suite was built"):
        prepare_task(dataclasses.replace(task, seeds=(5,)), 5)
    with pytest.raises(ValueError, match="no recorded task"):
        twin_suite({"nope": path})


def _record(name: str, task: str, new: float, seen: float) -> dict:
    entry = {"primary": {"mean": new}, "primary_seen_people": {"mean": seen}}
    return {"name": name, "status": "ok", "created_utc": "2026", "tasks": {task: entry}}


def test_compare_ranks_gaps_and_leaves_out_the_bounds() -> None:
    from scipy.stats import spearmanr

    rec = {"a": 80.0, "b": 70.0, "c": 60.0, "d": 50.0, "oracle": 100.0, "random": 17.0}
    twin = {"a": 75.0, "b": 72.0, "c": 50.0, "d": 55.0, "oracle": 100.0, "random": 17.0}
    recs = [_record(p, "roag_new_people", v, v + 5) for p, v in rec.items()]
    twins = [_record(p, "roag_twin", v, v + 1) for p, v in twin.items()]
    twins.append({**_record("a", "roag_twin", 0.0, 0.0), "created_utc": "2025"})  # older
    comp = compare(twins, recs, "roag")
    assert comp.predictors[0] == "oracle" and set(NOT_RANKED) <= set(comp.predictors)
    ranked = ["a", "b", "c", "d"]
    assert comp.mean_gap == pytest.approx(np.mean([abs(twin[p] - rec[p]) for p in ranked]))
    expected = spearmanr([twin[p] for p in ranked], [rec[p] for p in ranked]).statistic
    assert comp.spearman == pytest.approx(expected) and comp.spearman < 1.0
    with pytest.raises(ValueError, match="2 predictor"):
        compare(twins[:2], recs, "roag")


def test_a_board_is_compared_by_its_mean_over_the_suite_s_tasks(capsys) -> None:
    """`board_compare` averages each predictor's early accuracy over the suite's tasks, reads
    only records of that suite's version, and the command prints it."""
    from leaderboard.protocol.suites import QUICK
    from leaderboard.protocol.twin import board_compare

    rec = {"a": 80.0, "b": 70.0, "c": 60.0, "oracle": 100.0}
    recs = [_record(p, "kinect_intent_new_people", v, v) for p, v in rec.items()]
    suite = dataclasses.replace(QUICK, tasks=QUICK.tasks[:2])
    board = []
    for p, (x, y) in {"a": (50.0, 70.0), "b": (60.0, 80.0), "c": (90.0, 40.0)}.items():
        r = _record(p, suite.tasks[0].name, x, x)
        r["tasks"][suite.tasks[1].name] = {"primary": {"mean": y}, "primary_seen_people": None}
        r["suite"] = {"name": suite.name, "version": suite.version}
        board.append(r)
    stale = _record("a", suite.tasks[0].name, 0.0, 0.0)
    board.append({**stale, "created_utc": "2027", "suite": {"name": "quick", "version": "0"}})
    comp = board_compare(board, suite, recs, "kinect_intent")
    assert comp.predictors == ("a", "b", "c")  # no oracle on the board: not compared
    assert list(comp.twin) == [60.0, 70.0, 65.0] and comp.spearman == pytest.approx(-0.5)


def test_twin_command_writes_scores_and_compares(kinect, tmp_path, monkeypatch, capsys) -> None:
    from leaderboard.execution.entries import builtin_entries
    from leaderboard.execution.runner import run_suite
    from leaderboard.protocol.store import save_result

    monkeypatch.setenv("REACH_LEADERBOARD_HOME", str(tmp_path / "board"))
    names = ["nearest_direction", "constant_velocity", "pft"]
    suite = dataclasses.replace(RECORDED, tasks=RECORDED.tasks[:1])
    rec_dir = tmp_path / "recorded"
    for r in run_suite(builtin_entries(names), suite, progress=False):
        save_result(r, rec_dir)
    out = tmp_path / "twins"
    argv = [
        "twin",
        "kinect_intent",
        "--out",
        str(out),
        "--score",
        "--recorded",
        str(rec_dir),
        "--predictors",
        *names,
    ]
    assert envs_main(argv) == 0
    text = capsys.readouterr().out
    assert (out / "kinect_intent-twin-default-s0.npz").is_file()
    assert "30 reaches, 6 targets" in text and "tracker kinect30-fitted: 20 Hz" in text
    assert "| nearest_direction |" in text and "Spearman" in text
    assert (tmp_path / "board" / "LEADERBOARD.md").is_file()
    assert envs_main(["twin", "kinect_intent", "--population", "nope", "--out", str(out)]) == 2
    assert "unknown population 'nope'" in capsys.readouterr().err


def test_twin_of_a_file_not_fetched_names_the_fetch_command(capsys, tmp_path: Path) -> None:
    assert envs_main(["twin", "roag", "--out", str(tmp_path)]) == 2
    assert "reach-envs fetch roag" in capsys.readouterr().err


def test_per_seed_early_scores_only_the_new_people_of_each_seed() -> None:
    from leaderboard.protocol.twin import main as twin_main
    from leaderboard.protocol.twin import per_seed_early

    per = {
        "primary": [100.0, 0.0, 50.0, 25.0, 75.0],
        "seed": [0, 0, 0, 1, 1],
        "person_seen": [False, True, False, False, True],
    }
    rec = {"tasks": {"kinect_intent_new_people": {"per_reach": per}}}
    assert per_seed_early(rec, "kinect_intent_new_people") == {0: 75.0, 1: 25.0}
    assert twin_main([]) == 2
