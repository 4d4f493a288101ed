"""Layouts, the data model, splits and exact dataset round trips."""

from __future__ import annotations

import numpy as np
import pytest

import human_models as hm
from human_models.synthesis import synthesize


def test_scene_table_drives_layouts():
    assert tuple(s.layout for s in hm.SCENES) == hm.LAYOUT_NAMES
    assert len(hm.LAYOUT_NAMES) == 6
    for spec in hm.SCENES:
        lay = hm.get_layout(spec.layout)
        assert lay.name == spec.layout and lay.env_id == spec.env_id


def test_layout_geometry_from_the_papers():
    sb = hm.get_layout("sort_bins")
    gaps = np.diff(sb.targets[:, 1])
    assert np.all((gaps >= 0.25) & (gaps <= 0.30))  # PFT: 25–30 cm apart, on a line
    assert np.ptp(sb.targets[:, 0]) == 0
    assert np.allclose(sb.targets[:, 0] - sb.starts[0, 0], 0.35)  # starts 35 cm from the bins
    assert np.allclose(sb.starts[:, 0], sb.starts[0, 0])  # ... on a parallel axis
    assert sb.n_motion_classes == 12
    hg = hm.get_layout("hint_grid")
    assert hg.n_targets == 176  # 16 × 11 cells of 5 cm
    assert np.isclose(np.ptp(hg.targets[:, 1]), 15 * 0.05)
    assert np.isclose(np.ptp(hg.targets[:, 0]), 10 * 0.05)
    ho = hm.get_layout("handover")
    assert ho.rate_hz == 30 and ho.n_targets == 4
    assert np.allclose(ho.workspace_high[:2] - ho.workspace_low[:2], 0.60)  # 60 × 60 cm
    assert np.all(ho.targets[:, :2] >= ho.workspace_low[:2])
    assert np.all(ho.targets[:, :2] <= ho.workspace_high[:2])
    assert np.allclose(ho.target_radius_m, 0.07)  # 14 cm bowls
    g22 = hm.get_layout("grid_2x2")
    assert np.isclose(np.ptp(g22.targets[:, 0]), 0.30) and np.isclose(
        np.ptp(g22.targets[:, 1]), 0.40
    )


@pytest.mark.parametrize("name", hm.LAYOUT_NAMES)
def test_layout_dict_round_trip_and_goals(name):
    lay = hm.get_layout(name)
    assert hm.Layout.from_dict(lay.to_dict()).equals(lay)
    assert lay.robot_goals.shape == (lay.n_targets, 7)
    q = lay.robot_goals[:, 3:]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    if lay.kind == "bins":
        # the robot's work place for target k keeps clear of target k
        d = np.linalg.norm(lay.robot_goals[:, :2] - lay.targets[:, :2], axis=1)
        assert np.all(d > 0.2)


def test_unknown_layout_lists_names():
    with pytest.raises(ValueError, match="sort_bins"):
        hm.get_layout("sortbins")


def test_trajectory_validation_and_repr():
    t = np.arange(5) / 10
    tr = hm.ReachTrajectory(t=t, hand=np.zeros((5, 3)), target=1, layout="x")
    assert "hand=(5, 3)" in repr(tr) and "0.0" not in repr(tr).split("duration")[0]
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        hm.ReachTrajectory(t=t, hand=np.zeros((4, 3)), target=0)
    with pytest.raises(ValueError, match="increasing"):
        hm.ReachTrajectory(t=t[::-1], hand=np.zeros((5, 3)), target=0)
    with pytest.raises(ValueError):
        tr.hand[0, 0] = 1.0  # frozen arrays


@pytest.fixture(scope="module")
def dataset():
    return synthesize("sort_bins", n_per_class=6, subjects=3, sensor="kinect30", seed=3)


def test_save_load_round_trip_is_exact(tmp_path, dataset):
    path = dataset.save(tmp_path / "ds.npz")
    back = hm.ReachDataset.load(path)
    assert back.equals(dataset)
    for a, b in zip(back, dataset, strict=True):
        assert a.hand.tobytes() == b.hand.tobytes()
        assert a.joints.tobytes() == b.joints.tobytes()
    assert back.layout.equals(dataset.layout)


def test_save_is_atomic_and_keeps_old_file_on_error(tmp_path, dataset):
    path = dataset.save(tmp_path / "ds.npz")
    before = path.read_bytes()
    bad = hm.ReachDataset(list(dataset), dataset.layout, meta={"x": object()})
    with pytest.raises(TypeError):
        bad.save(path)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ds.npz"]


@pytest.mark.parametrize(
    "payload",
    [b"", b"not a zip at all", b"PK\x03\x04" + b"\x00" * 40],
)
def test_load_malformed_npz_names_the_file(tmp_path, payload):
    p = tmp_path / "bad.npz"
    p.write_bytes(payload)
    with pytest.raises(hm.RecordedDataError, match=r"bad\.npz"):
        hm.ReachDataset.load(p)


def test_load_foreign_npz(tmp_path):
    p = tmp_path / "foreign.npz"
    np.savez(p, a=np.zeros(3))
    with pytest.raises(hm.RecordedDataError, match="missing"):
        hm.ReachDataset.load(p)


def test_random_split_is_deterministic_and_per_class(dataset):
    tr1, te1 = dataset.split_indices("random", seed=5, n_train_per_class=4)
    tr2, te2 = dataset.split_indices("random", seed=5, n_train_per_class=4)
    tr3, _ = dataset.split_indices("random", seed=6, n_train_per_class=4)
    assert np.array_equal(tr1, tr2) and np.array_equal(te1, te2)
    assert not np.array_equal(tr1, tr3)
    assert set(tr1).isdisjoint(te1) and len(tr1) + len(te1) == len(dataset)
    classes = dataset.motion_classes()
    assert np.all(np.bincount(classes[tr1]) == 4)
    with pytest.raises(ValueError, match="n_train_per_class"):
        dataset.split_indices("random", n_train_per_class=6)


def test_subject_and_target_splits(dataset):
    train, test = dataset.split("subject", test_subjects=["s01"])
    assert set(test.subjects) == {"s01"} and "s01" not in train.subjects
    train, test = dataset.split("target", test_targets=[2])
    assert set(test.targets) == {2} and 2 not in set(train.targets)
    with pytest.raises(ValueError, match="random"):
        dataset.split("bogus")


def test_importing_human_models_imports_no_pybullet_or_torch():
    import subprocess
    import sys

    code = (
        "import sys, human_models; "
        "bad = [m for m in ('torch', 'pybullet', 'gymnasium') if m in sys.modules]; "
        "print(','.join(bad))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_scene_rules_come_from_the_table_or_the_layout_kind():
    import dataclasses

    from human_models.layouts import HANDOVER_RULES, KIND_RULES, scene_rules

    for spec in hm.SCENES:
        assert scene_rules(hm.get_layout(spec.layout)) is spec.rules
    assert scene_rules(hm.get_layout("sort_bins")).work_height_m == 0.10
    assert scene_rules(hm.get_layout("handover")).closed_loop_handover
    assert scene_rules(hm.get_layout("assembly")).chained_starts
    # a layout outside the table (e.g. fitted to recorded data) runs with its kind's rules
    mine = dataclasses.replace(hm.get_layout("handover"), name="my_handover")
    assert scene_rules(mine) is HANDOVER_RULES
    mine = dataclasses.replace(hm.get_layout("sort_bins"), name="my_bins")
    assert scene_rules(mine) is KIND_RULES["bins"] and scene_rules(mine).work_height_m is None
