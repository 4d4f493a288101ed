"""Tests of `human_models.recorded`: CSV / npz / C3D loading, malformed files, `fit_layout`."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from human_models.data import ARM_ANGLE_NAMES, JOINT_NAMES, N_JOINTS, ReachDataset, ReachTrajectory
from human_models.errors import RecordedDataError
from human_models.layouts import get_layout
from human_models.recorded import fit_layout, load_recorded
from tests._reaches import rigid_body_reach

SORT_BINS = get_layout("sort_bins")


def reach(
    start: np.ndarray,
    end: np.ndarray,
    *,
    target: int,
    s: int = -1,
    subject: str = "s0",
    n: int = 25,
) -> ReachTrajectory:
    t = np.arange(n) / 120.0
    offsets = np.repeat(np.linspace(-0.3, 0.3, N_JOINTS)[:, None], 3, axis=1)
    angles = np.stack([np.cos(j * t) * 0.1 * j for j in range(6)], axis=1)
    return rigid_body_reach(
        t,
        start,
        end,
        offsets=offsets,
        stretch=0.1,
        arm_angles=angles,
        target=target,
        start=s,
        subject=subject,
        layout="sort_bins",
        meta={"rate_hz": 120.0},
    )


def make_dataset(seed: int = 0) -> ReachDataset:
    rng = np.random.default_rng(seed)
    trajs = []
    for i in range(8):
        k, s = i % 4, i % 3
        start = SORT_BINS.starts[s] + rng.normal(0, 0.01, 3)
        end = SORT_BINS.targets[k] + rng.normal(0, 0.01, 3)
        tr = reach(start, end, target=k, s=s, subject=f"p{i % 2}", n=20 + i)
        if i == 3:  # a dropout frame
            h, j, a = np.array(tr.hand), np.array(tr.joints), np.array(tr.arm_angles)
            h[5], j[5], a[5] = np.nan, np.nan, np.nan
            tr = tr.replace(hand=h, joints=j, arm_angles=a)
        trajs.append(tr)
    return ReachDataset(trajs, SORT_BINS)


def fmt(v: float) -> str:
    return "" if np.isnan(v) else repr(float(v))


def write_csv(
    ds: ReachDataset,
    path: Path,
    *,
    units: str = "m",
    names: bool = False,
    joints: bool = True,
    angles: bool = True,
) -> Path:
    scale = {"m": 1.0, "cm": 100.0, "mm": 1000.0}[units]
    cols = ["trajectory", "t", "hand_x", "hand_y", "hand_z", "target", "start", "subject"]
    if joints:
        cols += [f"{j}_{a}" for j in JOINT_NAMES for a in "xyz"]
    if angles:
        cols += list(ARM_ANGLE_NAMES)
    lines = [",".join(cols)]
    for i, tr in enumerate(ds):
        target = ds.layout.target_names[tr.target] if names else str(tr.target)
        for f in range(len(tr)):
            row = [f"reach{i}", repr(float(tr.t[f]))]
            row += [fmt(v * scale) for v in tr.hand[f]]
            row += [target, str(tr.start), tr.subject]
            if joints:
                row += [fmt(v * scale) for v in tr.joints[f].ravel()]
            if angles:
                row += [fmt(v) for v in tr.arm_angles[f]]
            lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n")
    return path


def assert_same_reaches(got: ReachDataset, want: ReachDataset, atol: float = 1e-12) -> None:
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert (a.target, a.start, a.subject) == (b.target, b.start, b.subject)
        np.testing.assert_allclose(a.t, b.t, rtol=0, atol=atol)
        np.testing.assert_allclose(a.hand, b.hand, rtol=0, atol=atol)
        np.testing.assert_allclose(a.joints, b.joints, rtol=0, atol=atol)
        np.testing.assert_allclose(a.arm_angles, b.arm_angles, rtol=0, atol=atol)


# -- CSV -------------------------------------------------------------------------------------------


def test_csv_round_trip(tmp_path):
    ds = make_dataset()
    got = load_recorded(write_csv(ds, tmp_path / "r.csv"), layout="sort_bins")
    assert got.layout is SORT_BINS
    assert_same_reaches(got, ds)
    assert np.isnan(got[3].hand[5]).all() and np.isfinite(got[3].hand[4]).all()
    assert got[0].meta["rate_hz"] == pytest.approx(120.0)
    assert got[0].meta["trajectory_id"] == "reach0" and got[0].layout == "sort_bins"
    assert got.meta["format"] == "csv" and got.meta["layout_fitted"] is False


@pytest.mark.parametrize("units", ["mm", "cm"])
def test_csv_units_give_the_same_data(tmp_path, units):
    ds = make_dataset()
    in_m = load_recorded(write_csv(ds, tmp_path / "m.csv"), layout="sort_bins")
    other = load_recorded(
        write_csv(ds, tmp_path / f"{units}.csv", units=units), layout="sort_bins", units=units
    )
    assert_same_reaches(other, in_m)


def test_csv_target_names_and_optional_columns(tmp_path):
    ds = make_dataset()
    p = write_csv(ds, tmp_path / "n.csv", names=True, joints=False, angles=False)
    got = load_recorded(p, layout=SORT_BINS)
    assert got.targets.tolist() == ds.targets.tolist()
    assert got[0].joints is None and got[0].arm_angles is None
    assert got[1].meta["target_name"] == "bin_2"


def test_csv_without_layout_maps_sorted_labels(tmp_path):
    p = tmp_path / "free.csv"
    rows = ["trajectory,t,hand_x,hand_y,hand_z,target"]
    ends = {"cup": (0.5, 0.1, 0.8), "apple": (0.5, -0.2, 0.8), "box": (0.6, 0.0, 0.85)}
    for i, (label, end) in enumerate([*ends.items(), ("cup", (0.52, 0.12, 0.8))]):
        rows.append(f"r{i},0.0,0.1,0.0,0.9,{label}")
        rows.append(f"r{i},0.1,{end[0]},{end[1]},{end[2]},{label}")
    p.write_text("\n".join(rows))
    got = load_recorded(p, rate_hz=10.0, name="kitchen")
    assert got.layout.name == "kitchen" and got.layout.target_names == ("apple", "box", "cup")
    assert got.targets.tolist() == [2, 0, 1, 2]
    np.testing.assert_allclose(got.layout.targets[2], [0.51, 0.11, 0.8], atol=1e-12)
    assert got[0].meta["rate_hz"] == 10.0 and got.meta["layout_fitted"] is True


def test_csv_t_is_shifted_to_zero_and_rows_may_interleave(tmp_path):
    p = tmp_path / "i.csv"
    p.write_text(
        "# recorded 2024-01-01\n"
        "trajectory,t,hand_x,hand_y,hand_z,target\n"
        "a,5.0,0,0,1,0\n"
        "b,7.0,1,1,1,1\n"
        "\n"
        "a,5.5,0.1,0,1,0\n"
        "b,7.5,,,,1\n"
        "b,8.0,1.2,1,1,1\n"
    )
    got = load_recorded(p, layout="grid_2x2")
    assert [len(tr) for tr in got] == [2, 3]
    np.testing.assert_array_equal(got[1].t, [0.0, 0.5, 1.0])
    assert got[1].meta["t0_s"] == 7.0
    assert np.isnan(got[1].hand[1]).all()
    assert got[0].rate_hz == pytest.approx(2.0)


HEADER = "trajectory,t,hand_x,hand_y,hand_z,target"
GOOD = [HEADER, "r1,0.0,0.1,0.2,0.9,0", "r1,0.1,0.2,0.2,0.9,0", "r2,0.0,0.1,0.2,0.9,1"]


def _joint_header(drop: str) -> str:
    cols = [f"{j}_{a}" for j in JOINT_NAMES for a in "xyz" if f"{j}_{a}" != drop]
    return HEADER + "," + ",".join(cols)


@pytest.mark.parametrize(
    ("lines", "line", "column", "what"),
    [
        (["trajectory,t,hand_x,hand_y,target", "r1,0,0,0,0"], 1, "hand_z", "missing column"),
        ([*GOOD[:2], "r1,0.1,0.2,abc,0.9,0"], 3, "hand_y", "expected a number"),
        ([*GOOD[:2], "r1,0.0,0.2,0.2,0.9,0"], 3, "t", "increase strictly"),
        ([*GOOD[:3], "r1,0.05,0.2,0.2,0.9,0"], 4, "t", "increase strictly"),
        ([*GOOD[:3], "r1,0.2,0.2,0.2,0.9,1"], 4, "target", "constant within a trajectory"),
        ([*GOOD[:3], "r2,0.2,0.2,0.2,0.9,bin_9"], 4, "target", "unknown target name 'bin_9'"),
        ([*GOOD[:3], "r2,0.2,0.2,0.2,0.9,7"], 4, "target", "layout 'sort_bins'"),
        ([*GOOD[:2], "r1,0.1,0.2,,0.9,0"], 3, "hand_y", "all three"),
        ([*GOOD[:2], "r1,0.1,0.2,inf,0.9,0"], 3, "hand_y", "finite"),
        ([*GOOD[:2], "r1,,0.2,0.2,0.9,0"], 3, "t", "time"),
        ([*GOOD[:2], "r1,0.1,0.2,0.2,0.9,"], 3, "target", "empty target"),
        ([*GOOD[:2], ",0.1,0.2,0.2,0.9,0"], 3, "trajectory", "empty trajectory id"),
        ([HEADER + ",frame", "r1,0,0,0,0,0,1"], 1, "frame", "unknown column"),
        ([HEADER + ",t", "r1,0,0,0,0,0,1"], 1, "t", "duplicate column"),
        ([_joint_header("elbow_l_y"), "r1" + ",0" * 43], 1, "elbow_l_y", "joint column set"),
        ([HEADER + ",start", "r1,0,0,0,0,0,x"], 2, "start", "integer start"),
    ],
)
def test_malformed_csv_names_line_and_column(tmp_path, lines, line, column, what):
    p = tmp_path / "bad.csv"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordedDataError) as ei:
        load_recorded(p, layout="sort_bins")
    msg = str(ei.value)
    assert str(p) in msg
    assert f"line {line}" in msg and f"'{column}'" in msg
    assert what in msg
    assert ei.value.where.startswith(f"line {line}")


def test_malformed_csv_line_numbers_count_comments_and_blanks(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text(f"# a comment\n\n{GOOD[0]}\n{GOOD[1]}\n# mid\nr1,0.1,x,0,0,0\n")
    with pytest.raises(RecordedDataError, match=r"line 6, column 'hand_x'"):
        load_recorded(p)


def test_wrong_field_count_names_the_line(tmp_path):
    p = tmp_path / "bad.csv"
    p.write_text(f"{GOOD[0]}\n{GOOD[1]}\nr1,0.1,0.2\n")
    with pytest.raises(RecordedDataError, match=r"line 3: 3 fields, expected 6"):
        load_recorded(p)


@pytest.mark.parametrize(
    ("text", "what"),
    [("", "empty file"), ("\n# only a comment\n", "empty file"), (HEADER + "\n", "no data rows")],
)
def test_empty_csv(tmp_path, text, what):
    p = tmp_path / "e.csv"
    p.write_text(text)
    with pytest.raises(RecordedDataError, match=what):
        load_recorded(p, layout="sort_bins")


def test_csv_without_layout_needs_two_targets(tmp_path):
    p = tmp_path / "one.csv"
    p.write_text("\n".join(GOOD[:3]) + "\n")
    with pytest.raises(RecordedDataError, match="layout="):
        load_recorded(p)


def test_start_out_of_range_for_layout(tmp_path):
    p = tmp_path / "s.csv"
    p.write_text(HEADER + ",start\nr1,0,0,0,0,0,5\n")
    with pytest.raises(RecordedDataError, match=r"line 2, column 'start'.*'sort_bins'"):
        load_recorded(p, layout="sort_bins")


def test_bad_options_raise_value_error(tmp_path):
    p = write_csv(make_dataset(), tmp_path / "r.csv")
    with pytest.raises(ValueError, match=r"'m', 'cm', 'mm'"):
        load_recorded(p, units="inch")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"'csv', 'npz', 'c3d'"):
        load_recorded(p, format="xlsx")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="format="):
        load_recorded(p.rename(tmp_path / "r.dat"))
    with pytest.raises(ValueError, match="unknown layout"):
        load_recorded(tmp_path / "r.dat", format="csv", layout="nope")
    with pytest.raises(TypeError, match="ignore_columns"):
        load_recorded(tmp_path / "r.dat", format="csv", target=1)
    with pytest.raises(FileNotFoundError):
        load_recorded(tmp_path / "missing.csv")


# -- npz -------------------------------------------------------------------------------------------


def test_npz_round_trip_and_layout_check(tmp_path):
    ds = make_dataset()
    p = ds.save(tmp_path / "ds.npz")
    assert load_recorded(p).equals(ds)
    assert load_recorded(p, layout="sort_bins").equals(ds)
    reaches = [reach(np.zeros(3), np.ones(3), target=8, subject="a")]
    big = ReachDataset(reaches, get_layout("grid_3x3")).save(tmp_path / "g.npz")
    with pytest.raises(RecordedDataError, match=r"trajectory 0.*'sort_bins' with 4 targets"):
        load_recorded(big, layout="sort_bins")


@pytest.mark.parametrize("damage", ["truncate", "random", "foreign"])
def test_npz_corrupted(tmp_path, damage):
    good = make_dataset().save(tmp_path / "ds.npz")
    p = tmp_path / "bad.npz"
    if damage == "truncate":
        p.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    elif damage == "random":
        p.write_bytes(np.random.default_rng(0).bytes(5000))
    else:
        np.savez(p, x=np.arange(3))
    with pytest.raises(RecordedDataError) as ei:
        load_recorded(p)
    assert str(p) in str(ei.value)


# -- fit_layout ------------------------------------------------------------------------------------


def test_fit_layout_targets_are_mean_end_points():
    ds = make_dataset()
    lay = fit_layout(ds.trajectories, name="fit")
    assert lay.name == "fit" and lay.kind == "bins" and lay.n_targets == 4
    for k in range(4):
        ends = []
        for tr in ds:
            if tr.target == k:
                ok = np.flatnonzero(np.isfinite(tr.hand[:, 0]))
                ends.append(tr.hand[ok[-1]])
        np.testing.assert_allclose(lay.targets[k], np.mean(ends, axis=0), rtol=0, atol=1e-12)
    for s in range(3):
        firsts = [tr.hand[0] for tr in ds if tr.start == s]
        np.testing.assert_allclose(lay.starts[s], np.mean(firsts, axis=0), atol=1e-12)
    assert not lay.free_start
    sl, sr = JOINT_NAMES.index("shoulder_l"), JOINT_NAMES.index("shoulder_r")
    for s in range(3):
        mids = [0.5 * (tr.joints[0, sl] + tr.joints[0, sr]) for tr in ds if tr.start == s]
        np.testing.assert_allclose(lay.human_bases[s, :2], np.mean(mids, axis=0)[:2], atol=1e-12)
    assert np.all(lay.human_bases[:, 2] == 0.0)
    assert lay.table_height_m < lay.targets[:, 2].min()
    # robot across the table from the person, beyond the farthest target
    assert lay.robot_base[0] > lay.targets[:, 0].max()
    # each robot goal sits above the target farthest from the human's target
    for k in range(4):
        far = np.argmax(np.linalg.norm(lay.targets[:, :2] - lay.targets[k, :2], axis=1))
        np.testing.assert_allclose(lay.robot_goals[k, :2], lay.targets[far, :2])
    hands = np.concatenate([tr.hand for tr in ds])
    hands = hands[np.isfinite(hands[:, 0])]
    assert np.all(hands >= lay.workspace_low) and np.all(hands <= lay.workspace_high)
    assert lay.rate_hz == pytest.approx(120.0)
    assert np.all(lay.target_radius_m > 0)
    # the layout is valid and serializable
    assert lay.equals(type(lay).from_dict(lay.to_dict()))
    ReachDataset(ds.trajectories, lay)


def test_fit_layout_free_start_and_errors():
    a = reach(np.array([0.1, 0.0, 0.9]), np.array([0.5, 0.2, 0.8]), target=0)
    b = reach(np.array([0.1, 0.1, 0.9]), np.array([0.5, -0.2, 0.8]), target=1)
    lay = fit_layout([a, b])
    assert lay.free_start and lay.n_starts == 1
    np.testing.assert_allclose(lay.starts[0], [0.1, 0.05, 0.9])
    # without joints the person stands behind the start, the body to the left of a right hand
    a2, b2 = a.replace(joints=None), b.replace(joints=None)
    right, left = fit_layout([a2, b2]), fit_layout([a2, b2], hand_side="left")
    assert right.human_bases[0, 0] < right.starts[0, 0]
    assert right.human_bases[0, 1] > right.starts[0, 1] > left.human_bases[0, 1]
    assert left.hand_side == "left"
    with pytest.raises(ValueError, match="at least 2 targets"):
        fit_layout([a])
    c = reach(np.zeros(3), np.ones(3), target=2)
    with pytest.raises(ValueError, match="no reach to target 1"):
        fit_layout([a, c])


def test_fit_layout_with_base_keeps_its_fields():
    ds = make_dataset()
    lay = fit_layout(ds.trajectories[:4], name="refit", base=SORT_BINS)
    assert lay.target_names == SORT_BINS.target_names and lay.name == "refit"
    assert lay.robot_base.tolist() == SORT_BINS.robot_base.tolist()
    np.testing.assert_allclose(lay.targets[0], ds[0].hand[-1], atol=1e-12)


# -- C3D -------------------------------------------------------------------------------------------


MARKERS = ["RFIN", *[f"M{i:02d}" for i in range(N_JOINTS)], "EXTRA"]
MARKER_MAP = {"RFIN": "hand", **{f"M{i:02d}": j for i, j in enumerate(JOINT_NAMES)}}


def write_c3d(path: Path, ds: ReachDataset, *, rate: float = 120.0, events: bool = True) -> Path:
    """All reaches of `ds` back to back in one capture (mm), one start/end event pair each."""
    ezc3d = pytest.importorskip("ezc3d")  # the C3D tests need the `mocap` extra
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(MARKERS)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    frames = []
    for tr in ds:
        frames.append(np.concatenate([tr.hand[:, None], tr.joints, tr.hand[:, None] * 0], axis=1))
    xyz = np.concatenate(frames) * 1000.0  # (F, M, 3) mm
    pts = np.ones((4, len(MARKERS), xyz.shape[0]))
    pts[:3] = xyz.transpose(2, 1, 0)
    c["data"]["points"] = pts
    if events:
        f = 0
        for tr in ds:
            c.add_event([0, f / rate], "Right", f"start:{ds.layout.target_names[tr.target]}")
            c.add_event([0, (f + len(tr) - 1) / rate], "General", "end")
            c.add_event([0, f / rate], "Left", "start:bin_1")  # the other hand: ignored
            f += len(tr)
    c.write(str(path))
    return path


def test_c3d_round_trip_with_events(tmp_path):
    ds = make_dataset()[:4]
    p = write_c3d(tmp_path / "cap.c3d", ds)
    got = load_recorded(p, layout="sort_bins", marker_map=MARKER_MAP, subject="p0")
    assert len(got) == len(ds)
    for a, b in zip(got, ds, strict=True):
        assert a.target == b.target and len(a) == len(b) and a.subject == "p0"
        np.testing.assert_allclose(a.t, b.t, atol=1e-9)
        # C3D stores float32 millimetres
        np.testing.assert_allclose(a.hand, b.hand, atol=1e-6, equal_nan=True)
        np.testing.assert_allclose(a.joints, b.joints, atol=1e-6, equal_nan=True)
        assert a.arm_angles is None and a.meta["rate_hz"] == 120.0
    assert np.isnan(got[3].hand[5]).all()


def test_c3d_target_and_segments_keywords(tmp_path):
    ds = make_dataset()[:2]
    p = write_c3d(tmp_path / "cap.c3d", ds, events=False)
    one = load_recorded(p, marker_map={"RFIN": "hand"}, target="bin_3", layout=SORT_BINS)
    assert len(one) == 1 and one[0].target == 2 and one[0].joints is None
    assert len(one[0]) == len(ds[0]) + len(ds[1]) and one[0].subject == "cap"
    n0 = len(ds[0])
    segs = [(0.0, (n0 - 1) / 120, "0"), (n0 / 120, (n0 + len(ds[1]) - 1) / 120, "1")]
    two = load_recorded(p, marker_map={"RFIN": "hand"}, segments=segs, rate_hz=120.0)
    assert [len(tr) for tr in two] == [len(ds[0]), len(ds[1])]
    np.testing.assert_allclose(two[1].hand, ds[1].hand, atol=1e-6, equal_nan=True)
    assert two.layout.name == "recorded" and two.layout.n_targets == 2


def test_c3d_errors(tmp_path, monkeypatch):
    ds = make_dataset()[:2]
    p = write_c3d(tmp_path / "cap.c3d", ds, events=False)
    with pytest.raises(RecordedDataError, match=r"POINT:LABELS.*'LFIN'"):
        load_recorded(p, marker_map={"LFIN": "hand"}, target=0, layout=SORT_BINS)
    with pytest.raises(RecordedDataError, match="no reach found"):
        load_recorded(p, marker_map={"RFIN": "hand"}, layout=SORT_BINS)
    with pytest.raises(ValueError, match="marker_map is required"):
        load_recorded(p, target=0, layout=SORT_BINS)
    with pytest.raises(ValueError, match="all 13"):
        load_recorded(p, marker_map={"RFIN": "hand", "M00": "neck"}, target=0, layout=SORT_BINS)
    with pytest.raises(RecordedDataError, match="outside the recording"):
        load_recorded(p, marker_map={"RFIN": "hand"}, segments=[(0.0, 99.0, 0)], layout=SORT_BINS)
    bad = tmp_path / "junk.c3d"
    bad.write_bytes(b"not a c3d file at all" * 20)
    with pytest.raises(RecordedDataError, match=r"junk\.c3d"):
        load_recorded(bad, marker_map={"RFIN": "hand"}, target=0, layout=SORT_BINS)
    monkeypatch.setitem(sys.modules, "ezc3d", None)
    with pytest.raises(ImportError, match=r"reach-envs\[mocap\]"):
        load_recorded(p, marker_map={"RFIN": "hand"}, target=0, layout=SORT_BINS)


def test_import_pulls_no_heavy_dependencies():
    code = (
        "import sys, human_models.recorded, human_models.sensors; "
        "bad = [m for m in ('torch', 'pybullet', 'ezc3d') if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
