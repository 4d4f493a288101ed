"""The sandbox as an attacker sees it: each hostile submission of ``tests/fixtures/attacks/``
against the jail (`leaderboard.trust.jail`), the byte protocol (`leaderboard.trust.wire`) and the
parent's
clock, each test asserting the outcome the attack was meant to change."""

from __future__ import annotations

import hashlib
import importlib.util
import json
import os
import pickle
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from leaderboard.trust import wire
from leaderboard.trust.failures import SubmissionFailure
from leaderboard.trust.jail import DEFAULT_NPROC, ISOLATION_KEYS, OUTPUT_CAP_BYTES, tree
from leaderboard.trust.jail_sweep import sweep_stale
from leaderboard.trust.sandbox import FactorySpec, Limits, SandboxedPredictor, validate_factory
from tests._procs import kill_and_collect, live

ROOT = Path(__file__).resolve().parents[1]
ATTACKS = Path(__file__).parent / "fixtures" / "attacks"
LINUX = sys.platform.startswith("linux")
pytestmark = pytest.mark.skipif(not LINUX, reason="the jail's isolation is Linux-only")


def _spec(name: str, factory: str = "make") -> FactorySpec:
    return FactorySpec(f"{ATTACKS / name}.py:{factory}")


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"attack_{name}", ATTACKS / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)  # type: ignore[union-attr]
    return mod


def _fails(spec: FactorySpec, **kw) -> SubmissionFailure:
    with pytest.raises(SubmissionFailure) as info:
        validate_factory(spec, timeout_s=kw.pop("timeout_s", 60), **kw)
    return info.value


def _with_cmdline(mark: str) -> list[int]:
    """Live (non-zombie) processes whose command line is ``sleep <mark>``."""
    out = []
    for p in Path("/proc").glob("[0-9]*"):
        try:
            argv = (p / "cmdline").read_bytes().split(b"\0")
            state = (p / "stat").read_text().rsplit(") ", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if argv[:2] == [b"sleep", mark.encode()] and state != "Z":
            out.append(int(p.name))
    return out


def _digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


# -- no pickle from the child ---------------------------------------------------------------------


@pytest.mark.parametrize("attack", ["pickle_config", "pickle_probs"])
def test_pickle_payloads_run_no_code_in_the_parent(attack, tmp_path, monkeypatch) -> None:
    marker = tmp_path / "marker"
    monkeypatch.setenv("REACH_ATTACK_MARKER", str(marker))
    pickle.loads(pickle.dumps(_load(attack).Payload()))  # the payload works when unpickled
    assert marker.exists()
    marker.unlink()
    if attack == "pickle_config":
        report = validate_factory(_spec(attack), timeout_s=60)
        assert report["predictor"]["config"] is None  # not JSON: dropped, not unpickled
        assert report["predictor"]["uses_label"] is False
    else:
        assert _fails(_spec(attack)).cause == "invalid_belief"
    assert not marker.exists(), "the child's payload ran code in the parent"


def test_wire_round_trip_and_refusals() -> None:
    buf = wire.encode("ok", {"a": 1}, {"probs": np.array([0.25, 0.75]), "mean": None})
    msg = wire.decode(buf)
    assert msg.status == "ok" and msg.value == {"a": 1} and list(msg.arrays) == ["probs"]
    assert np.array_equal(wire.belief_parts(msg.arrays, 2)[0], [0.25, 0.75])
    with pytest.raises(wire.WireError, match="shape"):
        wire.belief_parts(msg.arrays, 3)
    for bad in (buf[:-8], buf + b"\0" * 8, b"\xff\xff\xff\x7f{}", buf[:4] + b"[" * 40 + buf[44:]):
        with pytest.raises(wire.WireError):
            wire.decode(bad)
    long_fc = {"probs": np.ones(1), "forecast": np.zeros((wire.MAX_FORECAST_STEPS + 1, 3))}
    with pytest.raises(wire.WireError, match="forecast"):
        wire.belief_parts(wire.decode(wire.encode("ok", None, long_fc)).arrays, 1)


def test_oversized_forecasts_are_refused_before_the_parent_reads_them() -> None:
    from baselines.base import frames_of
    from human_models.layouts import get_layout
    from human_models.synthesis import synthesize

    lay = get_layout("sort_bins")
    ds = synthesize(lay, n_per_class=2, subjects=1, seed=0)
    with SandboxedPredictor(_spec("big_forecast"), Limits(60, 2048)) as sb:
        sb.fit(ds)
        sb.reset(lay)
        with pytest.raises(SubmissionFailure) as info:
            for fr in frames_of(ds[0]):
                sb.update(fr)
    assert info.value.cause == "invalid_belief"
    assert "bytes" in info.value.detail
    assert np.isnan(sb.last_ms), "the refused reply was recorded as an update"


# -- the jail -------------------------------------------------------------------------------------


def test_isolation_is_reported_for_every_key() -> None:
    report = validate_factory(FactorySpec(f"{ROOT}/tests/fixtures/bad_predictors.py:good"))
    iso = report["isolation"]
    assert set(ISOLATION_KEYS) <= set(iso) and all(isinstance(v, bool) for v in iso.values())
    assert iso["session"] and iso["output_cap"] and iso["memory_tree"]


def test_a_submission_in_a_private_folder_by_relative_path(tmp_path, monkeypatch) -> None:
    """A submission file in a folder only its owner may enter (pytest's ``tmp_path``), named
    relative to the working directory: the child (another uid, another working directory)
    still imports it."""
    shutil.copy(ROOT / "tests" / "fixtures" / "bad_predictors.py", tmp_path / "mine.py")
    monkeypatch.chdir(tmp_path)
    report = validate_factory(FactorySpec("mine.py:good"), timeout_s=60)
    assert report["updates_checked"] > 10


def test_store_and_repo_stay_untouched(tmp_path, monkeypatch) -> None:
    store = tmp_path / "results"
    shutil.copytree(ROOT / "docs" / "board" / "results", store)
    shared = Path("/tmp") / f"reach-attack-store-{os.getpid()}"  # readable by anyone
    shutil.copytree(store, shared, dirs_exist_ok=True)
    shared.chmod(0o777)  # even a world-writable store: the read-only mounts hold
    try:
        for target in (store, shared):
            before = _digest(target)
            monkeypatch.setenv("REACH_ATTACK_STORE", str(target))
            failure = _fails(_spec("writes_store"))
            assert failure.cause == "fit"
            assert "writes that worked: []" in failure.detail, failure.detail
            assert "scratch file written" in failure.detail  # its own temp dir is writable
            assert _digest(target) == before, "the submission changed the results folder"
    finally:
        shutil.rmtree(shared)
    assert not (ROOT / "pwned_by_submission.txt").exists()
    assert not (ROOT / "pwned_after_remount.txt").exists()
    assert not Path("/tmp/pwned_by_submission").exists()


@pytest.mark.slow
def test_the_jail_holds_under_an_unprivileged_parent(tmp_path) -> None:
    """The same attacks from a parent that is not root (a user namespace in which it is uid
    1000): the child gets its own user namespace and the read-only mounts still hold."""
    prefix = _unprivileged_prefix()
    store = tmp_path / "results"
    shutil.copytree(ROOT / "docs" / "board" / "results", store)
    before = _digest(store)
    script = (
        "import json\n"
        "from leaderboard.trust.failures import SubmissionFailure\n"
        "from leaderboard.trust.sandbox import FactorySpec, validate_factory\n"
        f"r = validate_factory(FactorySpec({_spec('double_fork').target!r}))\n"
        "try:\n"
        f"    validate_factory(FactorySpec({_spec('writes_store').target!r}))\n"
        "except SubmissionFailure as f:\n"
        "    print(json.dumps([r['isolation'], f.detail]))\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    env["REACH_ATTACK_STORE"] = str(store)
    out = subprocess.run(
        [*prefix, sys.executable, "-c", script],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    iso, detail = json.loads(out.stdout.strip().splitlines()[-1])
    assert iso["userns"] and iso["netns"] and iso["readonly_fs"], iso
    assert "writes that worked: []" in detail, detail
    assert _digest(store) == before
    time.sleep(1.0)
    assert not _with_cmdline(_load("double_fork").MARK)


def test_the_secret_is_not_in_the_child(monkeypatch, tmp_path) -> None:
    import leaderboard.trust.jail

    monkeypatch.setenv("REACH_LEADERBOARD_SECRET", "s3cret-value-xyz")
    report = validate_factory(_spec("reads_secret"), timeout_s=60)
    assert report["predictor"]["name"].startswith("found:")
    assert "s3cret-value-xyz" not in report["predictor"]["name"]
    # a key file anyone may read, in the submission's own folder (the one host folder the
    # child sees): visible to the child until the leaderboard hides it
    shutil.copy(ATTACKS / "reads_secret.py", tmp_path / "reads_secret.py")
    spec = FactorySpec(f"{tmp_path / 'reads_secret.py'}:make")
    key = tmp_path / "reach-test-key"
    key.write_text("file-secret-abc")
    key.chmod(0o644)
    monkeypatch.setenv("REACH_ATTACK_SECRET_FILE", str(key))
    monkeypatch.setattr(leaderboard.trust.jail, "_HIDDEN", set())
    assert "file-secret-abc" in validate_factory(spec)["predictor"]["name"]
    leaderboard.trust.jail.hide(key)
    report = validate_factory(spec)
    assert "file-secret-abc" not in report["predictor"]["name"]
    assert report["isolation"]["secrets_hidden"]


def test_no_process_survives_validate() -> None:
    mark = _load("double_fork").MARK
    assert not _with_cmdline(mark)
    validate_factory(_spec("double_fork"), timeout_s=60)  # fit waits for the grandchild
    time.sleep(1.0)
    left = _with_cmdline(mark)
    for p in left:
        os.kill(p, signal.SIGKILL)
    assert not left, "the setsid grandchild outlived validate"


def _unprivileged_prefix() -> list[str]:
    """The command prefix that starts a process as uid 1000 of a user namespace (or skip)."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare(1) to start an unprivileged parent")
    probe = subprocess.run(["unshare", "-U", "--map-user=1000", "true"], capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot start an unprivileged parent: {probe.stderr.decode().strip()}")
    return ["unshare", "-U", "--map-user=1000", "--map-group=1000"]


@pytest.mark.parametrize("parent_kind", ["as is", "unprivileged"])
def test_a_sigterm_ignoring_child_dies_with_a_killed_parent(parent_kind: str) -> None:
    """SIGKILL of the leaderboard process while the submission (which ignores SIGTERM, and
    whose child does too) sleeps in fit: no process of the submission is left."""
    prefix = _unprivileged_prefix() if parent_kind == "unprivileged" else []
    mark = _load("ignores_sigterm").MARK
    script = (
        "from leaderboard.trust.sandbox import FactorySpec, validate_factory\n"
        f"validate_factory(FactorySpec({str(_spec('ignores_sigterm').target)!r}), timeout_s=600)\n"
    )
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), *sys.path])}
    parent = subprocess.Popen([*prefix, sys.executable, "-c", script], env=env)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not _with_cmdline(mark):
            time.sleep(0.2)
        assert _with_cmdline(mark), "the submission did not start its child"
        procs = set(tree(parent.pid)) - {parent.pid}
        left = kill_and_collect(parent, lambda: set(_with_cmdline(mark)) | live(procs), 5.0)
        assert not left, f"processes {sorted(left)} outlived the killed leaderboard"
    finally:
        if parent.poll() is None:
            parent.kill()
        parent.wait()
        sweep_stale(force=True)  # the killed parent's cgroups and folder


@pytest.mark.slow
@pytest.mark.parametrize("how", ["cgroup", "watch"])
def test_memory_of_a_forking_submission_is_capped_for_the_tree(how, monkeypatch) -> None:
    """Three forks of 450 MiB each (each under the 1024 MiB per-process limit, 1350 MiB
    together): the tree's memory never exceeds the limit by more than the sampling slack, with
    a memory cgroup where one can be made and with the parent's watch without one."""
    import leaderboard.trust.jail

    if how == "watch":
        monkeypatch.setattr(leaderboard.trust.jail, "_cgroups", lambda *a: {})
    from human_models.layouts import get_layout
    from human_models.synthesis import synthesize

    limit = 1024
    monkeypatch.setenv("REACH_ATTACK_MB", "450")
    ds = synthesize(get_layout("sort_bins"), n_per_class=2, subjects=1, seed=0)
    peak = [0.0]
    with SandboxedPredictor(_spec("forks_memory"), Limits(60, limit)) as sb:
        groups = dict(sb.jail.groups)  # (removed when the jail is killed)
        done = threading.Event()

        def sample() -> None:  # proportional set size: shared pages counted once
            while not done.is_set():
                peak[0] = max(peak[0], sum(_pss_mb(p) for p in tree(sb.pid)))
                time.sleep(0.02)

        watcher = threading.Thread(target=sample, daemon=True)
        watcher.start()
        try:
            sb.fit(ds)
            outcome = "ok"
        except SubmissionFailure as exc:
            outcome = exc.cause
        done.set()
        watcher.join()
    if how == "cgroup" and "memory" not in groups:
        pytest.skip("no memory cgroup can be made here (the watch variant covers the cap)")
    assert outcome in ("ok", "memory")
    assert peak[0] > 400, "the forks did not allocate (the test would prove nothing)"
    assert peak[0] <= limit * 1.1, f"the tree held {peak[0]:.0f} MiB against {limit} MiB"


def _pss_mb(pid: int) -> float:
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1]) / 1024
    except (OSError, ValueError):
        pass
    return 0.0


def test_forks_are_capped() -> None:
    failure = _fails(_spec("fork_bomb"))
    forked = int(failure.detail.split("forked ")[1].split()[0])
    assert 0 < forked < DEFAULT_NPROC, f"{forked} forks against a cap of {DEFAULT_NPROC}"


def test_printed_output_is_capped_and_the_run_goes_on() -> None:
    from human_models.layouts import get_layout
    from human_models.synthesis import synthesize

    ds = synthesize(get_layout("sort_bins"), n_per_class=2, subjects=1, seed=0)
    with SandboxedPredictor(_spec("prints"), Limits(120, 2048)) as sb:
        sb.fit(ds)
        jail = sb.jail
        assert jail is not None
        time.sleep(0.5)
        assert jail.output_bytes >= 50 * 2**20
        kept = (jail.workdir.parent / "output.log").stat().st_size
    assert kept <= OUTPUT_CAP_BYTES


def test_no_network_from_the_child(monkeypatch) -> None:
    iso = validate_factory(FactorySpec(f"{ROOT}/tests/fixtures/bad_predictors.py:good"))
    if not iso["isolation"]["netns"]:
        pytest.skip("no network namespace on this kernel (unshare(CLONE_NEWNET) refused)")
    with socket.socket() as listener:
        listener.bind(("127.0.0.1", 0))
        listener.listen(1)
        listener.setblocking(False)
        monkeypatch.setenv("REACH_ATTACK_PORT", str(listener.getsockname()[1]))
        validate_factory(_spec("connects"), timeout_s=60)  # raises if it connected
        with pytest.raises(BlockingIOError):
            listener.accept()


# -- the parent's clock, clear exits --------------------------------------------------------------


@pytest.mark.slow
def test_latency_is_timed_by_the_parent() -> None:
    honest = validate_factory(_spec("patches_clock", "honest"), timeout_s=60)
    patched = validate_factory(_spec("patches_clock", "patched"), timeout_s=60)
    h, p = honest["update_ms_median"], patched["update_ms_median"]
    assert h >= 1.5 and p >= 1.5, (h, p)  # each update sleeps 2 ms
    assert 0.5 <= p / h <= 2.0, (h, p)
    assert patched["fit_s"] >= 0.25 and honest["fit_s"] >= 0.25  # fit sleeps 0.3 s


def test_replies_sent_ahead_are_refused() -> None:
    failure = _fails(_spec("sends_ahead"))
    assert failure.cause == "protocol", failure.message
    assert "before" in failure.detail


@pytest.mark.parametrize(
    ("factory", "cause", "text"),
    [
        ("sys_exit", "exit", "SystemExit(3)"),
        ("interrupt", "interrupt", "KeyboardInterrupt"),
        ("os_exit", "os_exit", "status 7"),
    ],
)
def test_exits_are_named(factory: str, cause: str, text: str) -> None:
    failure = _fails(_spec("exits", factory))
    assert failure.cause == cause, failure.message
    assert text in failure.detail
