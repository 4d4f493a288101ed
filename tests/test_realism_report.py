"""The realism measures (`human_models.realism`) against independent computations on constructed
reaches, and ``reach-envs realism`` end to end on small recorded files and synthesized data."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from human_models import ReachDataset, ReachTrajectory, get_layout
from human_models.realism import (
    ONSET_FRACTION,
    between_person_sd,
    endpoint_scatter,
    measure_dataset,
    reach_measures,
    within_person_sd,
)
from leaderboard.cli.envs import main

RATE = 120.0


def _mj(s: np.ndarray) -> np.ndarray:
    return 10 * s**3 - 15 * s**4 + 6 * s**5


def _reach(p0, p1, duration=1.2, **fields) -> ReachTrajectory:
    """A straight minimum-jerk reach from `p0` to `p1` (m) at 120 Hz."""
    t = np.arange(round(duration * RATE) + 1) / RATE
    hand = np.asarray(p0) + _mj(t / t[-1])[:, None] * (np.asarray(p1) - np.asarray(p0))
    return ReachTrajectory(t=t, hand=hand, **fields)


def _tau_on() -> float:
    """Onset of a minimum-jerk reach, fraction of its time: speed 30τ²(1-τ)² = 5 % of its
    peak 30/16."""
    return brentq(lambda s: 30 * s**2 * (1 - s) ** 2 - ONSET_FRACTION * 30 / 16, 1e-6, 0.5)


def test_straight_minimum_jerk_reach() -> None:
    """Straightness 1, speed peak at half the movement, duration between the 5 % crossings."""
    p0, p1 = np.array([0.3, -0.2, 0.9]), np.array([0.7, 0.1, 0.95])
    m = reach_measures(_reach(p0, p1, target=0), cutoff_hz=None)
    tau = _tau_on()
    assert m.straightness == pytest.approx(1.0, abs=1e-12)
    assert m.peak_time_frac == pytest.approx(0.5, abs=1e-9)
    assert m.duration_s == pytest.approx(1.2 * (1 - 2 * tau), abs=2 / RATE)
    assert np.allclose(m.start_m, p0 + _mj(np.array([tau]))[0] * (p1 - p0), atol=2e-3)
    filtered = reach_measures(_reach(p0, p1, target=0))
    assert filtered.straightness == pytest.approx(1.0, abs=1e-3)
    assert filtered.peak_time_frac == pytest.approx(0.5, abs=0.01)
    assert filtered.duration_s == pytest.approx(m.duration_s, abs=3 / RATE)


def test_arc_straightness_is_chord_over_arc() -> None:
    """A quarter circle swept with a minimum-jerk angle: over the detected movement the
    straightness is the chord over the arc of the angle swept."""
    t = np.arange(145) / RATE
    theta = 0.5 * math.pi * _mj(t / t[-1])
    hand = np.column_stack([0.5 + 0.3 * np.cos(theta), 0.3 * np.sin(theta), np.full(t.size, 0.9)])
    m = reach_measures(ReachTrajectory(t=t, hand=hand, target=0), cutoff_hz=None)
    tau = _tau_on()
    sweep = 0.5 * math.pi * (_mj(np.array([1 - tau]))[0] - _mj(np.array([tau]))[0])
    assert m.straightness == pytest.approx(2 * math.sin(sweep / 2) / sweep, abs=3e-3)


def test_dropouts_and_a_dwell_leave_the_measures() -> None:
    """NaN frames inside the reach and a still hold after it change nothing the window sees."""
    tr = _reach([0.3, -0.2, 0.9], [0.7, 0.1, 0.9], target=0)
    ref = reach_measures(tr, cutoff_hz=None)
    hand = tr.hand.copy()
    hand[40:43] = np.nan
    gappy = reach_measures(tr.replace(hand=hand), cutoff_hz=None)
    assert gappy.duration_s == pytest.approx(ref.duration_s)
    assert gappy.straightness == pytest.approx(1.0, abs=1e-9)
    t = np.concatenate([tr.t, tr.t[-1] + np.arange(1, 61) / RATE])
    held = np.vstack([tr.hand, np.repeat(tr.hand[-1:], 60, axis=0)])
    dwell = reach_measures(ReachTrajectory(t=t, hand=held, target=0), cutoff_hz=None)
    assert dwell.duration_s == pytest.approx(ref.duration_s)
    with pytest.raises(ValueError, match="never moves"):
        reach_measures(ReachTrajectory(t=t, hand=np.ones((t.size, 3)), target=0))


def test_start_spread_within_and_between_people() -> None:
    """Per-person offsets (cm) -2, 0, 2, 4 in x with ±0.5 cm trials give the SD of the offsets
    between people and 0.5·sqrt(n/(n-1)) within, from either start label."""
    offsets = np.array([-2.0, 0.0, 2.0, 4.0]) / 100
    trial = np.array([-0.005, 0.005, -0.005, 0.005])
    pts, people, groups = [], [], []
    for p, off in enumerate(offsets):
        for g, anchor in enumerate(([0.2, -0.2, 0.9], [0.2, 0.2, 0.9])):
            for d in trial:
                pts.append(np.asarray(anchor) + np.array([off + d, 0.0, 0.0]))
                people.append(f"p{p}")
                groups.append(g)
    pts = np.array(pts)
    between = between_person_sd(pts, people, groups)
    assert between[0] == pytest.approx(np.std(offsets, ddof=1), abs=1e-12)
    assert between[1:] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert within_person_sd(pts, people, groups)[0] == pytest.approx(0.005 * math.sqrt(4 / 3))


def test_measure_dataset_recovers_known_offsets_and_scatter() -> None:
    """The whole pipeline on straight reaches: a person's offset moves the start and the end
    alike, so the between-person start SD is the offsets' SD and each target's end-point scatter
    their RMS about the mean."""
    layout = get_layout("sort_bins")
    offsets = np.array([-0.03, -0.01, 0.01, 0.03])
    trajs = []
    for p, off in enumerate(offsets):
        for k in range(2):
            for _ in range(2):
                p0 = layout.starts[0] + [0.0, off, 0.0]
                trajs.append(
                    _reach(
                        p0, layout.targets[k] + [0.0, off, 0.0], target=k, start=0, subject=f"p{p}"
                    )
                )
    m = measure_dataset(ReachDataset(trajs, layout), n_boot=50)
    assert m.n_people == 4 and m.n_reaches == 16
    assert m.start_between_m[1] == pytest.approx(np.std(offsets, ddof=1), abs=2e-4)
    # the onset lies 5 % of peak speed into the reach: < 0.5 mm along each target's direction
    assert m.start_within_m == pytest.approx([0.0, 0.0, 0.0], abs=5e-4)
    rms = math.sqrt(np.mean((offsets - offsets.mean()) ** 2))
    assert m.endpoint_scatter_m[:2] == pytest.approx([rms, rms], abs=2e-4)
    assert np.isnan(m.endpoint_scatter_m[2:]).all()
    assert m.straightness.mean == pytest.approx(1.0, abs=1e-3)
    assert m.start_between_ci_m[0, 1] <= m.start_between_m[1] + 1e-12


def test_endpoint_scatter_of_a_ring() -> None:
    ring = np.array([[0.01, 0, 0], [-0.01, 0, 0], [0, 0.01, 0], [0, -0.01, 0]]) + np.array(
        [0.5, 0, 0.9]
    )
    out = endpoint_scatter(np.vstack([ring, ring * 2]), [0] * 4 + [1] * 4, 3)
    assert out[0] == pytest.approx(0.01)
    assert out[1] == pytest.approx(np.sqrt(((ring * 2 - (ring * 2).mean(0)) ** 2).sum(1).mean()))
    assert np.isnan(out[2])


def test_folds_and_early_accuracy_agree_with_offline() -> None:
    """The folds hold every person out once and never fit on a test reach; a reach's early
    accuracy averages to the mean of M4; the oracle loses nothing on unseen people."""
    import baselines
    from human_models.synthesis import synthesize
    from leaderboard.protocol.offline import evaluate_offline
    from leaderboard.protocol.realism import early_accuracy, predictor_drops, seen_unseen_folds

    ds = synthesize("grid_2x2", n_per_class=6, subjects=3, sensor="vicon120", seed=1)
    subj = np.array([tr.subject for tr in ds])
    folds = seen_unseen_folds(ds, folds=3, seed=0)
    assert sorted(p for _, _, u in folds for p in set(subj[u])) == list(ds.subjects)
    for fit, seen, unseen in folds:
        assert not set(fit) & (set(seen) | set(unseen)) and not set(seen) & set(unseen)
        assert set(subj[seen]) <= set(subj[fit]) and not set(subj[unseen]) & set(subj[fit])
    res = evaluate_offline(baselines.make("nearest_direction").fit(ds), ds)
    assert early_accuracy(res).mean() == pytest.approx(np.mean(list(res.m4.values())))
    (oracle,) = predictor_drops(ds, ["oracle"], n_boot=50, progress=False)
    assert oracle.seen.mean == oracle.unseen.mean == 100.0 and oracle.drop.mean == 0.0


def _write_csv(path, people=("alice", "bob")) -> None:
    """Two people's straight reaches to four targets (3 each), in the CSV format."""
    rng = np.random.default_rng(0)
    targets = np.array([[0.6, -0.3, 0.9], [0.6, 0.0, 0.9], [0.6, 0.3, 0.9], [0.8, 0.0, 0.9]])
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["trajectory", "t", "hand_x", "hand_y", "hand_z", "target", "subject"])
        for p, person in enumerate(people):
            for k, goal in enumerate(targets):
                for r in range(3):
                    p0 = np.array([0.25, 0.05 * p, 0.9]) + rng.normal(0, 0.005, 3)
                    tr = _reach(p0, goal + rng.normal(0, 0.01, 3), duration=0.9 + 0.1 * p, target=k)
                    for t, h in zip(tr.t[::4], tr.hand[::4], strict=True):
                        w.writerow(
                            [f"{person}{k}{r}", f"{t:.4f}", *(f"{v:.5f}" for v in h), k, person]
                        )


ARGS = ["--predictors", "nearest_direction", "constant_velocity", "--n-boot", "50", "--no-progress"]


@pytest.mark.parametrize("fmt", ["csv", "npz"])
def test_command_on_a_recorded_file(tmp_path, capsys, fmt) -> None:
    """Recorded (CSV, or the package's .npz) beside the synthesized population with the same
    people and about as many reaches: tables printed, figure and JSON written."""
    from human_models.recorded import load_recorded

    data = tmp_path / "rec.csv"
    _write_csv(data)
    if fmt == "npz":
        data = load_recorded(data, name="rec").save(tmp_path / "rec.npz")
    out = tmp_path / "out"
    assert main(["realism", "--data", str(data), "--out", str(out), *ARGS]) == 0
    text = capsys.readouterr().out
    assert "| recorded rec | 2 | 24 |" in text and "nearest_direction" in text
    assert (out / "realism.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    synth, rec = json.loads((out / "realism.json").read_text())
    assert (synth["label"], rec["label"]) == ("synthesized", "recorded")
    assert synth["measures"]["n_people"] == rec["measures"]["n_people"] == 2
    assert abs(synth["measures"]["n_reaches"] - 24) <= 4
    assert [d["predictor"] for d in rec["drops"]] == ["nearest_direction", "constant_velocity"]
    assert not any(d["error"] for r in (synth, rec) for d in r["drops"])
    dur = rec["measures"]["duration_s"]
    assert 0.7 < dur["lo"] <= dur["mean"] <= dur["hi"] < 1.0


def test_command_on_synthesized_scenes(tmp_path, capsys) -> None:
    out = tmp_path / "out"
    argv = [
        "realism",
        "--layout",
        "grid_2x2",
        "sort_bins",
        "--subjects",
        "3",
        "--n-per-class",
        "4",
        "--out",
        str(out),
        *ARGS,
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "| synthesized grid_2x2 | 3 | 16 |" in text and "synthesized sort_bins" in text
    assert [r["layout"] for r in json.loads((out / "realism.json").read_text())] == [
        "grid_2x2",
        "sort_bins",
    ]
    assert (out / "realism.png").stat().st_size > 10_000


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda rows: [r[:5] + r[6:] for r in rows], "target"),
        (
            lambda rows: [rows[0], [*rows[1][:3], "x", *rows[1][4:]], *rows[2:]],
            "line 2, column 'hand_y'",
        ),
    ],
)
def test_command_refuses_a_malformed_file(tmp_path, capsys, edit, message) -> None:
    """A file missing a column or with a bad number: status 2, an error naming the file and
    what is wrong, and nothing written."""
    good = tmp_path / "good.csv"
    _write_csv(good)
    with open(good, newline="") as fh:
        rows = list(csv.reader(fh))
    bad = tmp_path / "bad.csv"
    with open(bad, "w", newline="") as fh:
        csv.writer(fh).writerows(edit(rows))
    out = tmp_path / "out"
    assert main(["realism", "--data", str(bad), "--out", str(out), *ARGS]) == 2
    err = capsys.readouterr().err
    assert "reach-envs realism: error:" in err and str(bad) in err and message in err
    assert not out.exists()


def test_command_needs_two_people(tmp_path, capsys) -> None:
    data = tmp_path / "one.csv"
    _write_csv(data, people=("alice",))
    assert main(["realism", "--data", str(data), "--out", str(tmp_path / "o"), *ARGS]) == 2
    assert "at least 2 people" in capsys.readouterr().err


def test_population_spread_moves_people_apart() -> None:
    """Identical people (spread 0) differ in their mean start by no more than their trials'
    scatter allows; a wider population (spread 2) puts them centimetres apart."""
    from leaderboard.protocol.realism import synthesize_scene

    def between(spread: float) -> float:
        ds = synthesize_scene("grid_2x2", n_per_class=8, subjects=4, population_spread=spread)
        return float(np.linalg.norm(measure_dataset(ds, n_boot=20).start_between_m))

    assert between(0.0) < 0.01 < between(2.0)
