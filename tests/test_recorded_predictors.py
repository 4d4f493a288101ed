"""Every seed predictor on a recorded-format layout, cross-person.

The fake recording: reaches of a 6-target table (one start, targets on an arc 35 cm away) by
four synthetic subjects, written to a CSV file as a motion-capture system would give them: no
layout, no start label, every position turned by 180° about z, shifted and in centimetres. The
layout is fitted on loading; one subject is held out.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
import torch

from baselines.base import frames_of
from baselines.medirl.mdp import (
    FORWARD_AXES,
    axes_matrix,
    layout_forward_axis,
    to_grid_xy,
    to_world_xy,
)
from baselines.registry import make
from human_models import JOINT_NAMES, LAYOUT_NAMES, Layout, ReachDataset, get_layout
from human_models.layouts import clear_goals
from human_models.recorded import load_recorded
from human_models.synthesis import synthesize
from leaderboard.protocol.offline import M4_FRACTIONS, evaluate_offline

YAW_RAD = math.pi  # the recording frame faces the robot frame's -x
OFFSET_M = np.array([0.8, -0.5, 0.1])
N_TARGETS = 6


def table6() -> Layout:
    """A 6-target table: targets on an arc of 35 cm around the one start, -60°..60°."""
    base = get_layout("sort_bins")
    start = base.starts[1]
    ang = np.radians(np.linspace(-60.0, 60.0, N_TARGETS))
    targets = start + 0.35 * np.column_stack([np.cos(ang), np.sin(ang), np.zeros(N_TARGETS)])
    starts = start[None]
    return dataclasses.replace(
        base,
        name="table6",
        targets=targets,
        target_names=tuple(f"t{k}" for k in range(6)),
        target_radius_m=np.full(N_TARGETS, 0.03),
        starts=starts,
        start_radius_m=0.02,
        human_bases=base.human_bases[1:2],
        robot_goals=clear_goals(targets, starts, targets, 0.25),
    )


def write_csv(ds: ReachDataset, path: Path) -> Path:
    """The reaches as a recorded CSV (cm, moved frame, no start label)."""
    c, s = math.cos(YAW_RAD), math.sin(YAW_RAD)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    cols = ["trajectory", "t", "hand_x", "hand_y", "hand_z", "target", "subject"]
    lines = [",".join(cols + [f"{j}_{a}" for j in JOINT_NAMES for a in "xyz"])]
    for i, tr in enumerate(ds):
        pts = (np.concatenate([tr.hand[:, None], tr.joints], axis=1) @ rot.T + OFFSET_M) * 100.0
        for f in range(len(tr)):
            cells = [f"r{i}", repr(float(tr.t[f]))] + [repr(float(v)) for v in pts[f, 0]]
            cells += [str(tr.target), tr.subject] + [repr(float(v)) for v in pts[f, 1:].ravel()]
            lines.append(",".join(cells))
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[ReachDataset, ReachDataset]:
    ds = synthesize(table6(), n_per_class=8, subjects=4, seed=3)
    path = write_csv(ds, tmp_path_factory.mktemp("rec") / "table6.csv")
    rec = load_recorded(path, units="cm")
    assert rec.meta["layout_fitted"] and rec.layout.n_targets == N_TARGETS
    return rec.split("subject", test_subjects=[rec.subjects[-1]])


def test_fitted_layout_faces_the_recording_frame(recorded):
    train, _ = recorded
    # the person faces the robot frame's +x, i.e. the recording frame's -x
    assert layout_forward_axis(train.layout) == "-x"
    assert {layout_forward_axis(get_layout(n)) for n in LAYOUT_NAMES} == {"+x"}


def test_grid_frames_round_trip_exactly():
    xy = np.random.default_rng(0).normal(size=(20, 2))
    for axis in FORWARD_AXES:
        a = axes_matrix(axis)
        assert np.linalg.det(a) == 1.0 and np.array_equal(to_world_xy(to_grid_xy(xy, a), a), xy)
    assert np.shares_memory(to_grid_xy(xy, np.eye(2)), xy)  # the world frame: untouched
    with pytest.raises(ValueError, match="forward axis"):
        axes_matrix("x")


#: early accuracy (%) each tiny predictor must reach on the held-out person (chance: 16.7 %)
MIN_EARLY = {"pft": 45.0, "gmm": 45.0, "hint": 50.0, "medirl": 50.0, "fst_trans": 50.0}


@pytest.mark.parametrize("name", sorted(MIN_EARLY))
def test_seed_predictor_beats_chance_cross_person(recorded, name):
    torch.set_num_threads(1)
    train, test = recorded
    pred = make(name, preset="tiny").fit(train)
    res = evaluate_offline(pred, test, pass_start=False)  # raises on any invalid belief
    early = float(np.mean(res.accuracy_at(M4_FRACTIONS)))
    assert early >= MIN_EARLY[name], f"{name}: early accuracy {early:.1f} %"


def test_hint_start_relative_inputs(recorded):
    torch.set_num_threads(1)
    train, test = recorded
    pred = make("hint", preset="tiny", inputs="hand_start").fit(train)
    res = evaluate_offline(pred, test, pass_start=False)
    assert float(np.mean(res.accuracy_at(M4_FRACTIONS))) >= MIN_EARLY["hint"]
    # streaming (first valid frame kept by `update`) and the whole-reach batch agree
    tr = test[0]
    means, _ = pred.predict_sequence(tr.hand)
    pred.reset(test.layout)
    streamed = np.array([pred.update(f).mean for f in frames_of(tr)])
    np.testing.assert_allclose(streamed, means, atol=1e-6)
    with pytest.raises(ValueError, match="hand_residual=True"):
        make("hint", inputs="hand_start", hand_residual=False)


def test_medirl_checkpoint_keeps_the_grid_frame(recorded, tmp_path):
    torch.set_num_threads(1)
    train, test = recorded
    pred = make("medirl", preset="tiny").fit(train)
    assert np.array_equal(pred.fitted_state["axes"], axes_matrix("-x"))
    back = type(pred).load(pred.save(tmp_path / "m.npz"))
    tr = test[0]
    for p in (pred, back):
        p.reset(test.layout)
    gaps = []
    for f in frames_of(tr):
        a, b = pred.update(f), back.update(f)
        assert np.array_equal(a.probs, b.probs) and np.array_equal(a.forecast, b.forecast)
        if a.forecast is not None and len(a.forecast) > 1:
            gaps.append(float(np.linalg.norm(a.forecast[0, :2] - f.hand[:2])))
    # the forecast is in the world frame: its first cell is next to the hand (8 cells of ~6 cm)
    assert gaps and max(gaps) < 0.15
