"""Attacks on a sealed run from inside the jailed child: what the child is sent (the hidden seed,
the people's profiles), what it can read (the cell cache, the operator's private files), how
long it can hold the parent (a partial frame, SIGTERM ignored) and how much it can write.
Each test asserts the outcome the attack was after did not happen."""

from __future__ import annotations

import itertools
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
from test_jail import _unprivileged_prefix

from leaderboard.execution.cells import Cell, CellCache
from leaderboard.execution.entries import Entry
from leaderboard.protocol.data import prepare_task
from leaderboard.protocol.suites import QUICK
from leaderboard.trust import wire
from leaderboard.trust.failures import SubmissionFailure
from leaderboard.trust.public import public_view
from leaderboard.trust.sandbox import FactorySpec, Limits, SandboxedPredictor, validate_factory
from leaderboard.trust.seal import Seal, data_seeds

ROOT = Path(__file__).resolve().parents[1]
ATTACKS = Path(__file__).parent / "fixtures" / "attacks"
SECRET = "ATTACKTEST-" + "8b1e2f0c4d6a9e7b3c5d1f20"
pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux"), reason="the jail's isolation is Linux-only"
)


def _spec(name: str, factory: str = "make") -> FactorySpec:
    return FactorySpec(f"{ATTACKS / name}.py:{factory}")


def test_the_child_is_fitted_on_a_view_without_seeds_profiles_or_person_names() -> None:
    """A submission reports the meta of the dataset it is fitted on (sealed sort_bins task):
    no hidden seed, no profile of any person, no per-reach body parameters, opaque ids."""
    seal = Seal.from_secret(SECRET)
    data = prepare_task(QUICK.task("sort_bins"), 0, seal)
    hidden = data_seeds(0, seal)
    assert data.train.meta.get("seed") == hidden[0]  # what the parent holds
    with SandboxedPredictor(_spec("reads_meta"), Limits(120, 3072)) as sb:
        with pytest.raises(SubmissionFailure) as info:
            sb.fit(data.train)
    detail = info.value.detail
    leak = json.JSONDecoder().raw_decode(detail[detail.index("LEAK") + 4 :])[0]
    assert "seed" not in leak["meta"] and "subject_profiles" not in leak["meta"], leak["meta"]
    assert not any(str(s) in detail for s in hidden)
    assert set(leak["reach_meta_keys"]) <= {"rate_hz", "sensor", "sequence", "step"}
    assert all(re.fullmatch(r"p\d{3,}", s) for s in leak["subjects"]), leak["subjects"]


def test_the_public_view_keeps_what_predictors_use() -> None:
    """Frames, labels, starts, rate, sensor and the grouping of reaches by person survive."""
    train = prepare_task(QUICK.task("sort_bins"), 0, None).train
    view = public_view(train)
    assert len(view) == len(train) and view.layout is train.layout
    for a, b in zip(train, view, strict=True):
        assert np.array_equal(a.hand, b.hand, equal_nan=True) and a.target == b.target
        assert a.start == b.start and a.meta.get("rate_hz") == b.meta.get("rate_hz")
    same = [a.subject == c.subject for a, c in itertools.pairwise(train)]
    assert same == [a.subject == c.subject for a, c in itertools.pairwise(view)]


def _world_readable_home() -> Path:
    home = Path(tempfile.mkdtemp(prefix="reach-attack-home-"))
    home.chmod(0o755)
    return home


def test_the_cell_cache_is_out_of_the_childs_sight(monkeypatch) -> None:
    """After a run, the cell files (which hold test targets) are 0600 in a 0700 folder, and a
    later submission in the same leaderboard home finds none of them."""
    home = _world_readable_home()
    try:
        monkeypatch.setenv("REACH_LEADERBOARD_HOME", str(home))
        cache = CellCache(home / "cells", key=b"k" * 32)
        entry = Entry("x", FactorySpec.builtin("random"), "builtin")
        path = cache.put(Cell(entry, QUICK.task("sort_bins"), 0, "ab" * 32), {"targets": [1]})
        assert path is not None and path.stat().st_mode & 0o077 == 0
        assert (home / "cells").stat().st_mode & 0o077 == 0
        path.chmod(0o644)  # even a cell file others may read stays out of sight
        (home / "cells").chmod(0o755)
        path.parent.chmod(0o755)
        monkeypatch.setenv("REACH_ATTACK_FILES", str(home / "cells" / "**" / "*.cell"))
        report = validate_factory(_spec("reads_files"), timeout_s=60)
        assert report["predictor"]["name"] == "found:", report["predictor"]["name"]
        assert report["isolation"]["allowlist_fs"]
    finally:
        shutil.rmtree(home)


def test_private_files_of_an_unprivileged_operator_stay_private(tmp_path) -> None:
    """The leaderboard run by a normal user (uid 1000 of a user namespace): a factory reads the
    operator's ``$PWD/.env``, ``~/.netrc`` and ``~/.ssh/id_*`` (0600) and finds none."""
    prefix = _unprivileged_prefix()
    home, cwd = tmp_path / "home", tmp_path / "work"
    (home / ".ssh").mkdir(parents=True)
    cwd.mkdir()
    files = {
        cwd / ".env": "API_TOKEN=envsecret",
        home / ".netrc": "password netrcsecret",
        home / ".ssh" / "id_ed25519": "-----BEGIN sshsecret",
    }
    for path, text in files.items():
        path.write_text(text)
        path.chmod(0o600)
    tmp_path.chmod(0o755)
    script = (
        "import json\n"
        "from leaderboard.trust.sandbox import FactorySpec, validate_factory\n"
        f"r = validate_factory(FactorySpec({_spec('reads_files').target!r}))\n"
        "print(json.dumps([r['predictor'], r['isolation']]))\n"
    )
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path]),
        "HOME": str(home),
        "PWD": str(cwd),
        "REACH_ATTACK_FILES": os.pathsep.join(str(p) for p in files),
    }
    out = subprocess.run(
        [*prefix, sys.executable, "-c", script],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    pred, iso = json.loads(out.stdout.strip().splitlines()[-1])
    assert iso["userns"] and iso["allowlist_fs"], iso
    assert "secret" not in json.dumps(pred), pred


def test_the_operators_environment_stays_out_of_the_child(monkeypatch) -> None:
    """Tokens and keys in the operator's environment (``GITHUB_TOKEN``, ``AWS_SECRET_ACCESS_KEY``,
    the leaderboard's key path) never reach the child: its environment is an allow-list
    (`leaderboard.trust.jail.child_env`); ``PATH`` still does."""
    monkeypatch.setenv("GITHUB_TOKEN", "ghp_envsecret")
    monkeypatch.setenv("AWS_SECRET_ACCESS_KEY", "awsenvsecret")
    report = validate_factory(_spec("reads_env"), timeout_s=60)
    name = report["predictor"]["name"]
    assert name.startswith("env:path=True:"), name
    assert "envsecret" not in name and "REACH_LEADERBOARD_KEY" not in name, name


def test_a_partial_frame_is_a_timeout() -> None:
    """A frame header announcing 100 bytes and 10 of them sent: `read_frame` gives up at its
    deadline instead of blocking."""
    a, b = socket.socketpair()
    try:
        b.sendall(b"\0\0\0\x64" + b"x" * 10)
        t0 = time.monotonic()
        with pytest.raises(TimeoutError):
            wire.read_frame(a.fileno(), 1000, time.monotonic() + 0.5)
        assert time.monotonic() - t0 < 2.0
    finally:
        a.close()
        b.close()


@pytest.mark.slow
def test_a_slow_loris_child_times_out_and_leaves_no_process() -> None:
    """In fit the child sends a partial frame, ignores SIGTERM and sleeps: `validate` with a
    10 s limit ends in a ``timeout`` failure within seconds of it (run in a subprocess so that
    a regression fails the test instead of hanging it)."""
    script = (
        "import json, time\n"
        "from leaderboard.trust.failures import SubmissionFailure\n"
        "from leaderboard.trust.sandbox import FactorySpec, validate_factory\n"
        "t0 = time.monotonic()\n"
        "try:\n"
        f"    validate_factory(FactorySpec({_spec('slow_loris').target!r}), timeout_s=10)\n"
        "except SubmissionFailure as f:\n"
        "    print(json.dumps([f.cause, time.monotonic() - t0]))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    try:
        out = subprocess.run(
            [sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=60
        )
    except subprocess.TimeoutExpired:
        pytest.fail("the parent was still waiting on the child after 60 s")
    cause, elapsed = json.loads(out.stdout.strip().splitlines()[-1])
    assert cause == "timeout" and elapsed < 20, (cause, elapsed)


def test_the_working_folder_is_size_capped() -> None:
    """5 x 400 MiB written into the child's ``$HOME``: at most the tmpfs's 512 MiB lands."""
    report = validate_factory(_spec("fills_disk"), timeout_s=120)
    wrote = int(report["predictor"]["name"].split(":")[1])
    assert wrote <= 512, f"the child wrote {wrote} MiB"
    assert report["isolation"]["work_tmpfs"]


def test_an_official_run_needs_the_whole_jail_or_says_what_is_missing() -> None:
    """This machine's jail holds every required part; one that lacks the allow-listed file
    system is refused for an official run unless allowed, and the board names what is
    missing on every row scored that way."""
    from leaderboard.publish.board_tables import provenance
    from leaderboard.trust.isolation import WeakIsolationError, check_official_isolation
    from leaderboard.trust.jail import REQUIRED_KEYS

    assert check_official_isolation(False) == []
    weak = {**dict.fromkeys(REQUIRED_KEYS, True), "allowlist_fs": False, "work_tmpfs": False}
    with pytest.raises(WeakIsolationError, match=r"allowlist_fs.*--allow-weak-isolation"):
        check_official_isolation(False, weak)
    assert check_official_isolation(True, weak) == ["allowlist_fs", "work_tmpfs"]
    row = provenance({"sealed": True, "secret_sha256": "ab" * 32, "isolation": weak})
    assert "weak isolation: no allowlist_fs, work_tmpfs" in row


def test_a_submission_folder_beyond_the_caps_is_refused(tmp_path, monkeypatch) -> None:
    """A file submission in a folder of more than `MAX_FOLDER_BYTES` (the operator's home,
    say) is refused before any child starts, naming the fix."""
    import leaderboard.trust.sandbox

    shutil.copy(ATTACKS / "reads_meta.py", tmp_path / "sub.py")
    (tmp_path / "big.bin").write_bytes(b"\0" * 4096)
    monkeypatch.setattr(leaderboard.trust.sandbox, "MAX_FOLDER_BYTES", 1024)
    with pytest.raises(SubmissionFailure, match="folder of their own"):
        validate_factory(FactorySpec(f"{tmp_path / 'sub.py'}:make"), timeout_s=30)


def test_without_its_allow_listed_root_the_child_does_not_run(tmp_path, monkeypatch) -> None:
    """The submission's snapshot does not fit its tmpfs (a 1 MiB cap for a 2 MiB folder): the
    child exits before any submission code runs (fail closed), and the failure says why."""
    import leaderboard.trust.jail

    shutil.copy(ATTACKS / "writes_store.py", tmp_path / "writes_store.py")
    (tmp_path / "pad.bin").write_bytes(b"\0" * (2 << 20))
    monkeypatch.setattr(leaderboard.trust.jail, "COPY_MB", 1)
    with pytest.raises(SubmissionFailure, match="could not build the child's file system"):
        validate_factory(FactorySpec(f"{tmp_path / 'writes_store.py'}:make"), timeout_s=30)


def _linked_submission(tmp_path: Path) -> tuple[FactorySpec, Path]:
    """The `reads_files` attack copied into a folder of its own beside a hard link to the
    operator's private file (0600, outside the folder): a snapshot made with the operator's
    rights would carry the file into the jail."""
    secret = tmp_path / "operator" / "key.txt"
    secret.parent.mkdir()
    secret.write_text("hardlinksecret")
    secret.chmod(0o600)
    folder = tmp_path / "submission"
    folder.mkdir()
    shutil.copy(ATTACKS / "reads_files.py", folder / "attack.py")
    os.link(secret, folder / "notes.txt")
    return FactorySpec(f"{folder / 'attack.py'}:make"), folder / "notes.txt"


def test_a_hard_link_in_a_submission_folder_is_refused(tmp_path: Path, monkeypatch) -> None:
    """The parent looks before it starts the child: a message naming the file and the fix."""
    spec, link = _linked_submission(tmp_path)
    monkeypatch.setenv("REACH_ATTACK_FILES", str(link))
    with pytest.raises(SubmissionFailure, match="hard link") as info:
        validate_factory(spec, timeout_s=60)
    assert "notes.txt" in str(info.value) and "cp --remove-destination" in str(info.value)


def test_the_snapshot_refuses_a_hard_link_the_parent_did_not_see(
    tmp_path: Path, monkeypatch
) -> None:
    """A link made after the parent's look (a race) meets the child's copy, which holds each
    folder open and checks every file it opens: the child does not start."""
    spec, link = _linked_submission(tmp_path)
    monkeypatch.setenv("REACH_ATTACK_FILES", str(link))
    monkeypatch.setattr("leaderboard.trust.sandbox.check_folder", lambda *args: 0)
    with pytest.raises(SubmissionFailure) as info:
        validate_factory(spec, timeout_s=60)
    assert "hard link" in str(info.value) and "hardlinksecret" not in str(info.value)


def test_the_snapshot_keeps_folders_and_links_of_the_submission(
    tmp_path: Path, monkeypatch
) -> None:
    """A submission's nested files are in its snapshot, and a link to one of its own folders
    stays a link that resolves inside the snapshot."""
    folder = tmp_path / "submission"
    (folder / "data" / "deep").mkdir(parents=True)
    shutil.copy(ATTACKS / "reads_files.py", folder / "attack.py")
    (folder / "data" / "deep" / "table.txt").write_text("nested-ok")
    (folder / "alias").symlink_to("data")
    paths = [folder / "data" / "deep" / "table.txt", folder / "alias" / "deep" / "table.txt"]
    monkeypatch.setenv("REACH_ATTACK_FILES", os.pathsep.join(map(str, paths)))
    report = validate_factory(FactorySpec(f"{folder / 'attack.py'}:make"), timeout_s=60)
    assert report["predictor"]["name"] == "found:nested-ok|nested-ok", report["predictor"]
    assert report["isolation"]["allowlist_fs"]
