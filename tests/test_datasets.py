"""Tests of `human_models.datasets` and ``reach-envs fetch``: the pinned registry, checksum-first
fetching (download, no network, a file given by hand), the converters on small fake files of
each format, and the generated cards. Nothing is downloaded."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import re
import urllib.error
import urllib.request
import zipfile
from pathlib import Path

import joblib
import numpy as np
import pytest

from human_models.datasets import (
    DATASETS,
    ChecksumError,
    DatasetMissingError,
    DownloadError,
    dataset_path,
    fetch,
    load_dataset,
    verify,
)
from human_models.datasets.cards import SUMMARIES_HEADING, cards_markdown
from human_models.datasets.kinect import KINECT_RATE_HZ, REACH_ACTIONS
from human_models.datasets.roag import ROAG_RATE_HZ
from human_models.errors import RecordedDataError
from leaderboard.cli.envs import main

ROOT = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(7)
#: Fake item places (cm) of the six reach-and-take actions, and the hand's rest (cm).
ITEMS_CM = {a: np.array([40.0 + 8 * i, -30.0 + 12 * i, 80.0]) for i, a in enumerate(REACH_ACTIONS)}
REST_CM = np.array([10.0, 0.0, 95.0])


@pytest.fixture(autouse=True)
def data_home(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Every test gets its own data folder, and no test can reach the network."""
    home = tmp_path / "data"
    monkeypatch.setenv("REACH_ENVS_DATA", str(home))

    def no_network(*args, **kwargs):
        raise AssertionError("a test tried to download")

    monkeypatch.setattr(urllib.request, "urlopen", no_network)
    return home


def pin(monkeypatch: pytest.MonkeyPatch, name: str, data: bytes, calls: list | None = None):
    """Pin `name` to the digest of `data` (a fake file); with `calls`, replace its converter by a
    spy that records each call."""
    entry = dataclasses.replace(DATASETS[name], sha256=hashlib.sha256(data).hexdigest())
    if calls is not None:
        entry = dataclasses.replace(entry, convert=lambda path, rate: calls.append(path))
    monkeypatch.setitem(DATASETS, name, entry)
    return entry


def reach_cm(end: np.ndarray, n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    return REST_CM + s * (end - REST_CM) + RNG.normal(0.0, 0.2, (n, 3))


def kinect_part(per_action: int) -> dict:
    """A part of the pickle: `per_action` reaches to each item, plus non-reach actions."""
    traj, action = [], []
    for a in range(12):
        for k in range(per_action):
            end = ITEMS_CM.get(a, REST_CM + np.array([5.0, 5.0, -10.0]))
            traj.append(reach_cm(end, 12 + 3 * k + a))
            action.append(a)
    return {"traj": traj, "action": action}


def fake_kinect(tmp_path: Path) -> bytes:
    data = {"train": kinect_part(2), "valid": kinect_part(1), "test": kinect_part(2)}
    path = tmp_path / "fake_kinect.pkl"
    joblib.dump(data, path)
    return path.read_bytes()


#: Fake goals (mm) by interval_label, and the fake participants' rows.
GOALS_MM = {1: (400.0, -50.0, 100.0), 2: (400.0, 0.0, 100.0), 3: (400.0, 50.0, 150.0)}
#: The real files' columns, in their order: p01 adds the goal columns, p02-p07 end at the label.
HEADER = ",".join(
    [f"h_{m}_{a}" for m in ("Elbow", "Sh", "Wrist") for a in "xyz"]
    + ["h_Elbow_Angle_x", *(f"h_Shoulder_Angle_{a}" for a in "xyz")]
    + [*(f"h_Wrist_Angle_{a}" for a in "xyz"), *(f"h_Wrist_Mid_{a}" for a in "xyz")]
    + ["interval_label"]
)
GOAL_HEADER = HEADER + ",goal_x,goal_y,goal_z"
REST_MM = np.array([100.0, 0.0, 50.0])


def roag_csv(labels: list[int], n: int = 8, goals: bool = True, gap: int = 0) -> str:
    """A participant's CSV laid out as the real files: a reach of `n` frames per label, back to
    back (mid-wrist from the rest to the goal, the wrist marker 30 mm off), the goal columns only
    when `goals` (as in p01), `gap` rows of label 0 after each reach."""
    lines = [GOAL_HEADER if goals else HEADER]
    for lab in labels:
        goal = np.array(GOALS_MM[lab])
        for s in np.linspace(0.0, 1.0, n):
            mid = REST_MM + s * (goal - REST_MM)
            row = [0, 250, 300, 0, 200, 550, *(mid + 30.0), 30.0, -50, 14, 51, -6, 0.3, 0.3]
            row += [*mid, lab, *(goal if goals else ())]
            lines.append(",".join(f"{v:g}" for v in row))
        lines += [",".join(["0"] * 20 + [""] * (3 if goals else 0))] * gap
    return "\n".join(lines) + "\n"


def fake_roag(tmp_path: Path, members: dict[str, str] | None = None) -> bytes:
    members = members or {
        "all/p01_h_complete_data.csv": roag_csv([1, 2, 3]),
        "all/p02_h_complete_data.csv": roag_csv([2, 1, 3, 1], goals=False),
        "all/readme.txt": "not a participant file",
        "__MACOSX/all/._p01_h_complete_data.csv": "a resource fork, not a participant file",
    }
    path = tmp_path / "fake_roag.zip"
    with zipfile.ZipFile(path, "w") as zf:
        for name, text in members.items():
            zf.writestr(name, text)
    return path.read_bytes()


def place(data: bytes, name: str) -> Path:
    """Put `data` where dataset `name`'s file goes (as by hand)."""
    path = dataset_path(name)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data)
    return path


# -- the registry ------------------------------------------------------------------------------


def test_registry_pins_every_file_to_a_commit_and_a_digest() -> None:
    pinned = re.compile(r"https://raw\.githubusercontent\.com/[\w.-]+/[\w.-]+/[0-9a-f]{40}/\S+")
    for name, e in DATASETS.items():
        assert e.name == name and pinned.fullmatch(e.url), e.url
        assert re.fullmatch(r"[0-9a-f]{64}", e.sha256)
        assert e.commit in e.card.source and "Respect the owners' terms" in e.card.licence
    kinect = DATASETS["kinect_intent"]
    assert kinect.url.endswith("/7e2d7fcb984031ce7ab8b5bb5ed10b3cf73191fc/data/human_kinect.pkl")
    assert kinect.sha256.startswith("adc9017bd396") and kinect.filename == "human_kinect.pkl"
    assert DATASETS["roag"].sha256.startswith("61ad4b6b66d0")


def test_data_folder_follows_the_environment(data_home, monkeypatch) -> None:
    assert dataset_path("roag") == data_home / "roag" / "all_participants_data.zip"
    monkeypatch.delenv("REACH_ENVS_DATA")
    assert dataset_path("roag").parent.parent == Path.home() / ".cache" / "reach-envs"
    with pytest.raises(ValueError, match="unknown dataset 'nope'"):
        dataset_path("nope")


def test_docs_page_is_the_generated_cards() -> None:
    page = (ROOT / "docs" / "datasets.md").read_text(encoding="utf-8")
    fix = "run: python -m human_models.datasets.cards docs/datasets.md --summaries"
    cards, measured = page.split(SUMMARIES_HEADING)
    assert cards == cards_markdown() + "\n", fix
    for name in DATASETS:  # each dataset's --summary, measured on the real file
        assert f"reach-envs fetch {name} --from FILE --summary" in measured
    assert "343 reaches, 49 targets" in measured and "356 reaches, 6 targets" in measured
    assert f"{ROAG_RATE_HZ:g} Hz, an ASSUMPTION" in page and "kinect_intent" in page


# -- fetching: checksum first ------------------------------------------------------------------


def fake_urlopen(payload: bytes, seen: list[str]):
    def urlopen(url: str, timeout: float):
        seen.append(url)
        return io.BytesIO(payload)

    return urlopen


def test_download_with_the_wrong_checksum_is_refused_and_nothing_kept(
    tmp_path, monkeypatch
) -> None:
    calls: list = []
    entry = pin(monkeypatch, "kinect_intent", b"the right bytes", calls)
    seen: list[str] = []
    monkeypatch.setattr(urllib.request, "urlopen", fake_urlopen(b"tampered bytes", seen))
    with pytest.raises(ChecksumError, match="nothing was kept"):
        fetch("kinect_intent")
    assert seen == [entry.url]
    folder = dataset_path("kinect_intent").parent
    assert list(folder.iterdir()) == []  # neither the file nor a temporary one
    assert calls == []  # nothing parsed


def test_download_with_the_right_checksum_is_kept(tmp_path, monkeypatch) -> None:
    data = fake_kinect(tmp_path)
    pin(monkeypatch, "kinect_intent", data)
    seen: list[str] = []
    monkeypatch.setattr(urllib.request, "urlopen", fake_urlopen(data, seen))
    path = fetch("kinect_intent")
    assert path.read_bytes() == data and [p.name for p in path.parent.iterdir()] == [path.name]
    assert fetch("kinect_intent") == path and len(seen) == 1  # a verified file is not fetched again
    assert len(load_dataset("kinect_intent")) == 30


def test_no_network_names_the_url_and_from(monkeypatch) -> None:
    entry = DATASETS["roag"]

    def offline(url: str, timeout: float):
        raise urllib.error.URLError("Temporary failure in name resolution")

    monkeypatch.setattr(urllib.request, "urlopen", offline)
    with pytest.raises(DownloadError) as err:
        fetch("roag")
    msg = str(err.value)
    assert entry.url in msg and "reach-envs fetch roag --from PATH" in msg
    assert str(dataset_path("roag")) in msg
    assert not dataset_path("roag").exists()


def test_a_file_given_by_hand_is_verified_and_copied(tmp_path, monkeypatch) -> None:
    data = fake_roag(tmp_path)
    pin(monkeypatch, "roag", data)
    src = tmp_path / "downloaded.zip"
    src.write_bytes(data)
    path = fetch("roag", source=src)
    assert path == dataset_path("roag") and path.read_bytes() == data and src.exists()
    bad = tmp_path / "other.zip"
    bad.write_bytes(data + b"x")
    with pytest.raises(ChecksumError, match=r"other\.zip"):
        fetch("roag", source=bad)
    assert path.read_bytes() == data  # the good copy is untouched
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]
    with pytest.raises(ValueError, match="no such file"):
        fetch("roag", source=tmp_path / "missing.zip")


def test_load_checks_the_digest_before_parsing(tmp_path, monkeypatch) -> None:
    """A pickle is code: one that is not the pinned file is never unpickled."""
    with pytest.raises(DatasetMissingError, match="reach-envs fetch kinect_intent"):
        load_dataset("kinect_intent")
    marker = tmp_path / "unpickled"
    evil = io.BytesIO()
    joblib.dump(_Payload(str(marker)), evil)
    place(evil.getvalue(), "kinect_intent")
    pin(monkeypatch, "kinect_intent", b"the pinned file")
    with pytest.raises(ChecksumError, match="is not used"):
        load_dataset("kinect_intent")
    assert not marker.exists()
    with pytest.raises(ChecksumError):
        verify("kinect_intent")
    joblib.load(dataset_path("kinect_intent"))  # the payload is live: loading it runs it
    assert marker.read_text() == "ran"


class _Payload:
    """Unpickling this writes a file (what a malicious pickle could do)."""

    def __init__(self, path: str) -> None:
        self.path = path

    def __reduce__(self):
        return (Path.write_text, (Path(self.path), "ran"))


# -- the converters ----------------------------------------------------------------------------


def test_kinect_converter_keeps_the_reaches_in_metres(tmp_path, monkeypatch) -> None:
    data = fake_kinect(tmp_path)
    pin(monkeypatch, "kinect_intent", data)
    place(data, "kinect_intent")
    ds = load_dataset("kinect_intent")
    raw = joblib.load(dataset_path("kinect_intent"))
    assert len(ds) == (2 + 1 + 2) * 6 and ds.subjects == ("A", "B")
    assert ds.layout.target_names == (
        "card",
        "red_sharpie",
        "baymax",
        "scissors",
        "glue_stick",
        "black_sharpie",
    )
    assert sorted(np.bincount(ds.targets).tolist()) == [5] * 6
    ends = {k: [] for k in range(6)}
    for tr in ds:
        part = raw[tr.meta["part"]]
        i = tr.meta["index"]
        np.testing.assert_array_equal(tr.hand, np.asarray(part["traj"][i]) * 0.01)
        assert list(REACH_ACTIONS)[tr.target] == part["action"][i] == tr.meta["action"]
        assert tr.subject == ("B" if tr.meta["part"] == "test" else "A")
        np.testing.assert_allclose(np.diff(tr.t), 1.0 / KINECT_RATE_HZ)
        ends[tr.target].append(tr.hand[-1])
    for k, pts in ends.items():  # targets at the mean end points (independent computation)
        np.testing.assert_allclose(ds.layout.targets[k], np.mean(pts, axis=0), atol=1e-12)
    assert ds.layout.rate_hz == KINECT_RATE_HZ and ds.meta["units_in_file"] == "cm"
    train, test = ds.split("subject", test_subjects=["B"])
    assert (len(train), len(test)) == (18, 12)
    slow = load_dataset("kinect_intent", rate_hz=10.0)
    np.testing.assert_allclose(np.diff(slow[0].t), 0.1)


def test_kinect_converter_names_a_malformed_part(tmp_path, monkeypatch) -> None:
    for data, match in (
        ({"train": kinect_part(1), "valid": kinect_part(1)}, "missing part 'test'"),
        (
            {
                **{p: kinect_part(1) for p in ("train", "valid")},
                "test": {"traj": [np.zeros((4, 2))], "action": [0]},
            },
            r"test\.traj\[0\].*\(T, 3\)",
        ),
        (
            {
                **{p: kinect_part(1) for p in ("train", "valid")},
                "test": {"traj": [np.zeros((4, 3))], "action": [12]},
            },
            "label 0..11",
        ),
    ):
        buf = io.BytesIO()
        joblib.dump(data, buf)
        pin(monkeypatch, "kinect_intent", buf.getvalue())
        place(buf.getvalue(), "kinect_intent")
        with pytest.raises(RecordedDataError, match=match):
            load_dataset("kinect_intent")


def test_roag_converter_reaches_goals_subjects_units(tmp_path, monkeypatch) -> None:
    """p01 has goal columns, p02 (as p02-p07 of the real files) only the labels."""
    data = fake_roag(tmp_path)
    pin(monkeypatch, "roag", data)
    place(data, "roag")
    ds = load_dataset("roag")
    assert len(ds) == 7 and ds.subjects == ("p01", "p02")
    assert ds.layout.target_names == ("goal_1", "goal_2", "goal_3")
    labels = [tr.meta["interval_label"] for tr in ds]
    assert labels == [1, 2, 3, 2, 1, 3, 1]  # a label seen again later is another reach
    assert [tr.target for tr in ds] == [lab - 1 for lab in labels]
    for tr in ds:
        goal_m = np.array(GOALS_MM[tr.meta["interval_label"]]) / 1000.0
        if tr.subject == "p01":
            np.testing.assert_allclose(tr.meta["goal_m"], goal_m)
        else:
            assert tr.meta["goal_m"] is None  # no goal columns in the file
        np.testing.assert_allclose(tr.hand[-1], goal_m, atol=1e-12)  # mid-wrist, mm -> m
        np.testing.assert_allclose(tr.hand[0], REST_MM / 1000.0, atol=1e-12)
        np.testing.assert_allclose(np.diff(tr.t), 1.0 / ROAG_RATE_HZ)
        assert len(tr) == 8 and tr.joints is None
    goals = np.array([GOALS_MM[k] for k in (1, 2, 3)]) / 1000.0
    np.testing.assert_allclose(ds.layout.meta["goals_m"], goals)
    np.testing.assert_allclose(ds.layout.targets, goals, atol=1e-12)  # the hands end there
    assert ds.meta["rate_assumed"] and ds.meta["hand_markers"] == ["h_Wrist_Mid"]
    assert ds.meta["n_reaches_with_goal"] == 3
    assert ds.meta["median_end_to_goal_m"] == pytest.approx(0.0, abs=1e-12)
    assert ds[1].meta["t0_s"] == pytest.approx(8 / ROAG_RATE_HZ)  # back to back
    fast = load_dataset("roag", rate_hz=200.0)
    np.testing.assert_allclose(np.diff(fast[0].t), 0.005)
    assert not fast.meta["rate_assumed"]


def test_roag_targets_are_the_labels_fitted_at_the_mean_end_points(tmp_path, monkeypatch) -> None:
    """Without any goal column, reaches are grouped by label across participants and each
    target sits at the mean end point of its reaches (people end in different places)."""
    members = {
        "p02_h_complete_data.csv": roag_csv([3, 1, 2], goals=False, gap=2),
        "p03_h_complete_data.csv": roag_csv([1, 3], goals=False).replace(
            ",400,-50,100,1\n", ",400,-30,100,1\n"
        ),
    }
    data = fake_roag(tmp_path, members)
    pin(monkeypatch, "roag", data)
    place(data, "roag")
    ds = load_dataset("roag")
    assert ds.subjects == ("p02", "p03") and ds.layout.target_names == (
        "goal_1",
        "goal_2",
        "goal_3",
    )
    assert [tr.target for tr in ds] == [2, 0, 1, 0, 2]
    assert ds.layout.meta["goals_m"] == [None, None, None] and ds.meta["n_reaches_with_goal"] == 0
    assert ds.meta["median_end_to_goal_m"] is None
    ends = {k: [tr.hand[-1] for tr in ds if tr.target == k] for k in range(3)}
    for k, pts in ends.items():
        np.testing.assert_allclose(ds.layout.targets[k], np.mean(pts, axis=0), atol=1e-12)
    np.testing.assert_allclose(ds.layout.targets[0], [0.4, -0.04, 0.1], atol=1e-12)
    assert ds[1].meta["t0_s"] == pytest.approx(10 / ROAG_RATE_HZ)  # 8 rows + 2 gap rows


def test_roag_converter_falls_back_to_the_wrist_marker(tmp_path, monkeypatch) -> None:
    text = roag_csv([1, 2], goals=False).replace("h_Wrist_Mid_", "h_Other_")
    data = fake_roag(tmp_path, {"p03_h_complete_data.csv": text})
    pin(monkeypatch, "roag", data)
    place(data, "roag")
    ds = load_dataset("roag")
    assert ds.subjects == ("p03",) and ds.meta["hand_markers"] == ["h_Wrist"]
    np.testing.assert_allclose(ds[0].hand[-1], (np.array(GOALS_MM[1]) + 30.0) / 1000.0)


def _with_cell(text: str, line: int, column: str, value: str) -> str:
    """`text` with the cell of `column` on (1-based) `line` replaced by `value`."""
    lines = text.splitlines()
    i = lines[0].split(",").index(column)
    cells = lines[line - 1].split(",")
    lines[line - 1] = ",".join([*cells[:i], value, *cells[i + 1 :]])
    return "\n".join(lines) + "\n"


def test_roag_converter_names_the_bad_cell(tmp_path, monkeypatch) -> None:
    good = roag_csv([1, 2])
    no_goal = roag_csv([1, 2], goals=False)
    for member, text, match in (
        (
            "p01",
            _with_cell(good, 4, "h_Wrist_Mid_x", "oops"),
            r"p01_h_complete_data\.csv, line 4, column 'h_Wrist_Mid_x'.*'oops'",
        ),
        ("p01", _with_cell(good, 3, "goal_x", "410"), r"lines 2-9: goal_x/y/z changes by 10 mm"),
        (
            "p02",
            no_goal.replace("interval_label", "label"),
            r"missing columns \['interval_label'\]",
        ),
        (
            "p02",
            _with_cell(no_goal, 10, "interval_label", "2.5"),
            r"line 10, column 'interval_label'.*got 2\.5",
        ),
        ("p01", good.replace(",goal_z", ",goal_w"), r"missing columns \['goal_z'\]: goal_x/y/z go"),
        ("p02", no_goal.replace("h_Wrist", "h_Hand"), r"need interval_label and h_Wrist_Mid"),
    ):
        data = fake_roag(tmp_path, {f"{member}_h_complete_data.csv": text})
        pin(monkeypatch, "roag", data)
        place(data, "roag")
        with pytest.raises(RecordedDataError, match=match):
            load_dataset("roag")
    data = fake_roag(
        tmp_path, {"a/p01_h_complete_data.csv": good, "b/p1_h_complete_data.csv": good}
    )
    pin(monkeypatch, "roag", data)
    place(data, "roag")
    with pytest.raises(
        RecordedDataError, match=r"more than one file for participant\(s\) \['p01'\]"
    ):
        load_dataset("roag")
    data = fake_roag(tmp_path, {"notes.csv": good})
    pin(monkeypatch, "roag", data)
    place(data, "roag")
    with pytest.raises(RecordedDataError, match="no participant file"):
        load_dataset("roag")


def test_summary_measures_durations_and_start_spreads(tmp_path, monkeypatch) -> None:
    from human_models.datasets.summary import summarize

    data = fake_kinect(tmp_path)
    pin(monkeypatch, "kinect_intent", data)
    place(data, "kinect_intent")
    ds = load_dataset("kinect_intent")
    s = summarize(ds)
    assert (s.n_reaches, s.n_targets, s.n_people, s.reaches_per_person) == (30, 6, 2, (12, 18))
    frames = np.array([len(tr) for tr in ds])
    assert s.duration_s[0] == pytest.approx(np.median(frames - 1) / KINECT_RATE_HZ)
    starts = {p: np.array([tr.hand[0] for tr in ds if tr.subject == p]) for p in ("A", "B")}
    dev = np.concatenate([v - v.mean(axis=0) for v in starts.values()])
    within = np.sqrt((dev**2).sum(axis=0) / (len(dev) - 2))
    np.testing.assert_allclose(s.start_within_cm, 100.0 * within, rtol=1e-9)
    means = np.array([v.mean(axis=0) for v in starts.values()])
    np.testing.assert_allclose(s.start_between_cm, 100.0 * means.std(axis=0, ddof=1), rtol=1e-9)


# -- the command -------------------------------------------------------------------------------


def test_fetch_command_end_to_end(tmp_path, monkeypatch, capsys) -> None:
    data = fake_kinect(tmp_path)
    pin(monkeypatch, "kinect_intent", data)
    src = tmp_path / "human_kinect.pkl"
    src.write_bytes(data)
    assert main(["fetch", "kinect_intent", "--from", str(src), "--summary"]) == 0
    out = capsys.readouterr().out
    assert str(dataset_path("kinect_intent")) in out and "Respect the owners' terms" in out
    assert "30 reaches, 6 targets (card, red_sharpie" in out and "['A', 'B']" in out
    assert "reaches per person: 12-18; reach duration: median" in out
    assert "start spread (SD x / y / z): within people" in out
    assert dataset_path("kinect_intent").read_bytes() == data

    def offline(url: str, timeout: float):
        raise urllib.error.URLError("no route to host")

    monkeypatch.setattr(urllib.request, "urlopen", offline)
    assert main(["fetch", "roag"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("reach-envs fetch: error:") and DATASETS["roag"].url in err
    assert "--from PATH" in err
    src.write_bytes(data + b"!")
    assert main(["fetch", "kinect_intent", "--from", str(src)]) == 2
    assert "nothing was kept" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["fetch", "nope"])
    assert "invalid choice: 'nope'" in capsys.readouterr().err
