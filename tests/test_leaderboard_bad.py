"""Bad submissions: each ends with a failure record naming the cause, a non-zero exit status,
and the existing results byte-identical."""

from __future__ import annotations

import hashlib
import importlib.util
from pathlib import Path

import pytest

from leaderboard.cli.board import submit
from leaderboard.execution.entries import Entry
from leaderboard.execution.runner import run_suite
from leaderboard.protocol.store import save_result
from leaderboard.trust.failures import SubmissionFailure
from leaderboard.trust.sandbox import FactorySpec, validate_factory
from tests._procs import kill_and_collect, live

pytestmark = pytest.mark.slow  # hostile submissions run to their limits in pools

FIX = Path(__file__).parent / "fixtures" / "bad_predictors.py"
_spec = importlib.util.spec_from_file_location("bad_predictors", FIX)
bad = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bad)  # type: ignore[union-attr]


def _digest(folder: Path) -> dict[str, str]:
    return {
        p.name: hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="module")
def store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store holding one real result (random on the tiny suite) and a rendered board."""
    folder = tmp_path_factory.mktemp("store")
    entry = Entry("random", FactorySpec.builtin("random"), "builtin")
    (rec,) = run_suite([entry], bad.tiny_suite(), progress=False)
    assert rec["status"] == "ok", rec["failures"]
    save_result(rec, folder / "results")
    (folder / "LEADERBOARD.md").write_text("board\n")
    return folder


CASES = sorted(bad.EXPECTED_CAUSE)


@pytest.mark.parametrize("kind", CASES)
def test_bad_submission_fails_cleanly(kind: str, store: Path, capsys) -> None:
    before = _digest(store)
    suite = bad.tiny_suite()
    if kind == "sleeps":
        suite = bad.with_budget(suite, 8.0)
    code = submit(
        f"{FIX}:{kind}",
        f"bad {kind}",
        suite,
        results_dir=store / "results",
        md_path=store / "LEADERBOARD.md",
        html_path=store / "index.html",
        progress=False,
    )
    err = capsys.readouterr().err
    assert code == 1
    cause = bad.EXPECTED_CAUSE[kind]
    assert f"[{cause}]" in err, err
    assert "fix:" in err
    assert _digest(store) == before, "a failed submission changed the store"


def test_missing_module_path_is_an_import_failure(store: Path, capsys) -> None:
    before = _digest(store)
    code = submit(
        "no_such_package_xyz.module:make",
        "missing",
        bad.tiny_suite(),
        results_dir=store / "results",
        md_path=store / "LEADERBOARD.md",
        html_path=store / "index.html",
        progress=False,
    )
    assert code == 1
    assert "[import]" in capsys.readouterr().err
    assert _digest(store) == before


def test_failure_messages_name_cause_and_fix() -> None:
    entry = Entry("nan", FactorySpec(f"{FIX}:nan_probs"))
    (rec,) = run_suite([entry], bad.tiny_suite(), progress=False, fail_fast=True)
    assert rec["status"] == "failed"
    (f,) = rec["failures"]
    assert f["cause"] == "invalid_belief"
    assert "NaN" in f["detail"]
    assert "normalize" in f["fix"]


def test_validate_accepts_good_and_rejects_bad() -> None:
    report = validate_factory(FactorySpec(f"{FIX}:good"), timeout_s=60)
    assert report["updates_checked"] > 10
    with pytest.raises(SubmissionFailure) as info:
        validate_factory(FactorySpec(f"{FIX}:wrong_length"), timeout_s=60)
    assert info.value.cause == "invalid_belief"
    assert "shape" in info.value.detail


def test_factory_spec_validation() -> None:
    with pytest.raises(ValueError, match="module:factory"):
        FactorySpec("no_colon_here")
    with pytest.raises(ValueError, match="builtin"):
        FactorySpec("pkg.mod:make", {"a": 1})


def _descendants(pid: int) -> set[int]:
    """Live descendants of `pid` (`leaderboard.trust.jail.tree` without `pid` itself)."""
    from leaderboard.trust.jail import tree

    return set(tree(pid)) - {pid}


#: start of a script that runs `run_suite` in a fresh interpreter with the bad-predictor
#: fixtures loaded as ``bad``
_SUITE_SCRIPT_HEAD = (
    "import importlib.util\n"
    "from leaderboard.execution.entries import Entry\n"
    "from leaderboard.execution.runner import run_suite\n"
    "from leaderboard.trust.sandbox import FactorySpec\n"
    f"spec = importlib.util.spec_from_file_location('bad', {str(FIX)!r})\n"
    "bad = importlib.util.module_from_spec(spec); spec.loader.exec_module(bad)\n"
)


def test_killed_run_leaves_no_processes_behind() -> None:
    """SIGKILL of a ``run_suite(workers=2)`` process (no cleanup code runs) while a submission
    sleeps in its sandbox: the pool workers and their sandbox children all end too
    (`die_with_parent`), instead of waiting forever on their pipes."""
    import subprocess
    import sys
    import time

    if not sys.platform.startswith("linux"):
        pytest.skip("PR_SET_PDEATHSIG and /proc are Linux-only")
    script = _SUITE_SCRIPT_HEAD + (
        f"e = Entry('slow', FactorySpec({str(FIX) + ':sleeps'!r}), 'submission')\n"
        "run_suite([e], bad.with_budget(bad.tiny_suite(), 600.0), workers=2, progress=False)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script])
    try:
        deadline = time.monotonic() + 120
        procs: set[int] = set()
        while time.monotonic() < deadline:  # the pool worker and its sandbox child are up
            procs = _descendants(parent.pid)
            if any(_descendants(p) for p in procs):
                break
            time.sleep(0.5)
        assert procs, "the run did not start its workers"
        time.sleep(3.0)  # the sandbox imports the submission and starts sleeping in fit
        procs = _descendants(parent.pid)
        left = kill_and_collect(parent, lambda: live(procs), 30.0)
        assert not left, f"processes {sorted(left)} outlived the killed run"
    finally:
        if parent.poll() is None:
            parent.kill()
        from leaderboard.trust.jail_sweep import sweep_stale

        sweep_stale(force=True)  # the killed run's jail cgroups and folder


def test_pool_run_ends_without_leaked_semaphores() -> None:
    """A ``run_suite(workers=2)`` of built-ins ends cleanly: each pool worker stops its warm
    sandbox as it exits, so the resource tracker has no leaked semaphores to warn about (it
    did, twice per run, when the sandboxes were killed with their workers)."""
    import subprocess
    import sys

    script = _SUITE_SCRIPT_HEAD + (
        "es = [Entry(n, FactorySpec(f'builtin:{n}', tiny=True), 'builtin')"
        " for n in ('pft', 'hint')]\n"
        "r = run_suite(es, bad.tiny_suite(), workers=2, progress=False, online=False)\n"
        "assert all(x['status'] == 'ok' for x in r), [x['status'] for x in r]\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=300
    )
    assert out.returncode == 0, out.stderr[-2000:]
    assert "leaked semaphore" not in out.stderr, out.stderr[-2000:]


def test_failures_cross_the_process_pool() -> None:
    """A failed task comes back from a pool worker whole (the failure is pickled there)."""
    import pickle

    from leaderboard.protocol.task_results import FailedTask

    f = SubmissionFailure("fit", "fit() raised ValueError('x')")
    back = pickle.loads(pickle.dumps(FailedTask("t", "sort_bins", 0, f, {"name": "p"}, 1.5)))
    assert back.as_dict() == FailedTask("t", "sort_bins", 0, f, {"name": "p"}, 1.5).as_dict()
    assert back.failure.cause == "fit" and back.failure.fix == f.fix
