"""Cells of a leaderboard run: the same records from one process, a process pool and the cell
cache; keys that change with the code, the suite and the seal; a killed run that resumes with
the missing cells only; a sealed run's cells that hold hidden seeds, never the key; `--backend
ray` without Ray says how to install it."""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from leaderboard.execution.cells import CellCache, CellSeal, cell_key, code_version, make_cells
from leaderboard.execution.entries import builtin_entries
from leaderboard.execution.runner import run_suite
from leaderboard.protocol.results import without_timings
from leaderboard.trust.seal import SPLIT_TAG, SYNTHESIS_TAG, Seal, data_seeds

FIX = Path(__file__).parent / "fixtures"
sys.path.insert(0, str(FIX))
import bad_predictors as bad  # noqa: E402

pytestmark = pytest.mark.slow  # pool runs, killed and resumed

ROOT = Path(__file__).resolve().parents[1]
KEY = b"0123456789abcdef" * 4
PREDICTORS = ["random", "nearest_direction"]


def two_seed_suite():
    """The tests' tiny `sort_bins` task with seeds 0 and 1 (2 predictors: 4 cells)."""
    suite = bad.tiny_suite()
    task = dataclasses.replace(suite.tasks[0], seeds=(0, 1))
    return dataclasses.replace(suite, tasks=(task,))


scores = without_timings  # records up to their wall-clock fields


@pytest.fixture(scope="module")
def serial() -> list[dict]:
    """The records of the 4 cells run one after another in this process, no cache."""
    recs = run_suite(builtin_entries(PREDICTORS), two_seed_suite(), progress=False)
    assert [r["status"] for r in recs] == ["ok", "ok"], [r["failures"] for r in recs]
    return recs


def test_pool_and_cache_give_the_serial_records(serial: list[dict], tmp_path: Path) -> None:
    """The process pool computes every cell once and stores it; a re-run reads all of them
    and computes none; both give the serial records, up to the timings."""
    cache = CellCache(tmp_path / "cells", key=KEY)
    pooled = run_suite(
        builtin_entries(PREDICTORS), two_seed_suite(), progress=False, workers=2, cache=cache
    )
    assert len(cache.writes) == 4 and not cache.hits
    assert scores(pooled) == scores(serial)
    again = CellCache(tmp_path / "cells", key=KEY)
    cached = run_suite(builtin_entries(PREDICTORS), two_seed_suite(), progress=False, cache=again)
    assert len(again.hits) == 4 and not again.writes
    assert scores(cached) == scores(serial)


def test_cell_keys_cover_code_suite_seed_seal_and_predictor(monkeypatch) -> None:
    suite = two_seed_suite()
    (e,), task = builtin_entries(["random"]), suite.tasks[0]
    key = cell_key(e, task, 0, suite, online=True, seal=None)
    assert key == cell_key(e, task, 0, suite, online=True, seal=None)  # deterministic
    other_suite = dataclasses.replace(suite, version="test-2")
    seal = Seal.from_secret("s" * 32)
    variants = {
        cell_key(e, task, 1, suite, online=True, seal=None),
        cell_key(e, task, 0, suite, online=False, seal=None),
        cell_key(e, task, 0, suite, online=True, seal=seal),
        cell_key(e, task, 0, other_suite, online=True, seal=None),
        cell_key(builtin_entries(["oracle"])[0], task, 0, suite, online=True, seal=None),
    }
    assert key not in variants and len(variants) == 5
    import leaderboard.execution.cells as cells

    monkeypatch.setattr(cells, "code_version", lambda: "another version of the code")
    assert cell_key(e, task, 0, suite, online=True, seal=None) != key


def test_an_edited_or_foreign_cell_is_a_miss(tmp_path: Path) -> None:
    (cell,) = make_cells(builtin_entries(["random"]), bad.tiny_suite(), online=True, seal=None)
    cache = CellCache(tmp_path, key=KEY)
    path = cache.put(cell, {"status": "ok", "value": 1})
    assert cache.get(cell) == {"status": "ok", "value": 1}
    assert CellCache(tmp_path, key=b"another key" * 4).get(cell) is None  # signed by another
    blob = bytearray(path.read_bytes())
    blob[-1] ^= 1
    path.write_bytes(bytes(blob))
    assert cache.get(cell) is None


def test_a_cell_seal_holds_the_hidden_seeds_not_the_key() -> None:
    seal = Seal.from_secret("an official secret of 32 chars!!")
    cs = CellSeal.of(seal, [3, 5])
    assert cs.key == 0 and cs.fingerprint == seal.fingerprint
    for s in (3, 5):
        assert data_seeds(s, cs) == data_seeds(s, seal)
        assert cs.seed(s, SPLIT_TAG) != s and cs.seed(s, SYNTHESIS_TAG) != s
    with pytest.raises(KeyError, match="seed 4"):
        data_seeds(4, cs)
    assert str(seal.key) not in repr(dataclasses.astuple(cs))


_RUN = """
import sys
sys.path.insert(0, {fix!r}); sys.path.insert(0, {tests!r})
from test_cells import PREDICTORS, KEY, two_seed_suite
from leaderboard.execution.cells import CellCache
from leaderboard.execution.entries import builtin_entries
from leaderboard.execution.runner import run_suite
if __name__ == "__main__":
    run_suite(builtin_entries(PREDICTORS), two_seed_suite(), progress=False,
              cache=CellCache({cells!r}, key=KEY))
"""


def test_a_killed_run_resumes_with_the_missing_cells_only(
    serial: list[dict], tmp_path: Path
) -> None:
    """Kill a run as soon as its first cell is stored; the re-run reads the stored cells
    (their files untouched), computes only the others, and gives the uninterrupted records."""
    folder = tmp_path / "cells"
    script = _RUN.format(fix=str(FIX), tests=str(ROOT / "tests"), cells=str(folder))
    proc = subprocess.Popen([sys.executable, "-c", script], cwd=tmp_path, start_new_session=True)
    deadline = time.monotonic() + 240
    while not list(folder.rglob("*.cell")) and proc.poll() is None:
        assert time.monotonic() < deadline, "no cell was stored in 240 s"
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    stored = {p: p.stat().st_mtime_ns for p in folder.rglob("*.cell")}
    assert 1 <= len(stored) < 4, f"the run was not killed half-way ({len(stored)} cells)"
    code_version.cache_clear()  # the code as the killed run read it (not this process's start)
    cache = CellCache(folder, key=KEY)
    resumed = run_suite(builtin_entries(PREDICTORS), two_seed_suite(), progress=False, cache=cache)
    assert len(cache.hits) == len(stored) and len(cache.writes) == 4 - len(stored)
    assert {p: p.stat().st_mtime_ns for p in stored} == stored
    assert scores(resumed) == scores(serial)


def test_ray_backend_without_ray_says_how_to_install(monkeypatch, tmp_path, capsys) -> None:
    from leaderboard.cli.board import main
    from leaderboard.execution.executors import BackendUnavailable, make_executor

    monkeypatch.setitem(sys.modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(BackendUnavailable, match=r"pip install 'reach-envs\[ray\]'"):
        make_executor("ray")
    monkeypatch.setenv("REACH_LEADERBOARD_HOME", str(tmp_path))
    argv = ["run", "--suite", "quick", "--predictors", "random", "--backend", "ray"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "reach-envs[ray]" in err and "Traceback" not in err
    assert not list(tmp_path.rglob("*.json")) and not list(tmp_path.rglob("*.cell"))
    with pytest.raises(ValueError, match="--backend ray"):
        make_executor("local", address="auto")


def test_cell_data_keeps_what_pooling_reads() -> None:
    """A cell keeps the seen/primary masks, targets and layout of its seed, equal to the data's
    (and none of the reaches)."""
    from leaderboard.execution.cells import CellData
    from leaderboard.protocol.data import prepare_task

    data = prepare_task(bad.tiny_suite().tasks[0], 0)
    light = CellData.of(data)
    assert np.array_equal(light.primary, data.primary)
    assert np.array_equal(light.seen, data.seen)
    assert np.array_equal(light.test.targets, data.test.targets)
    assert light.test.layout.name == data.test.layout.name
    assert len(json.dumps(light.primary.tolist())) < 10_000


def test_a_sealed_runs_jobs_carry_no_key() -> None:
    """What a sealed run sends its workers (pool or Ray task arguments) holds the cell's hidden
    seeds, never the seal or its key."""
    import pickle

    from leaderboard.execution.runner import _job

    seal = Seal.from_secret("an official secret of 32 chars!!")
    cells = make_cells(builtin_entries(["random"]), two_seed_suite(), online=True, seal=seal)
    key_bytes = pickle.encode_long(seal.key)  # how a pickle holds the int
    for i, cell in enumerate(cells):
        args = _job(i, cell, True, seal).args
        blob = pickle.dumps(args)
        assert key_bytes not in blob and str(seal.key).encode() not in blob
        (cs,) = [a for a in args if isinstance(a, Seal)]
        assert isinstance(cs, CellSeal) and cs.key == 0
        assert data_seeds(cell.seed, cs) == data_seeds(cell.seed, seal)


def test_a_job_no_ray_node_can_hold_is_refused_up_front() -> None:
    """Ray would wait for ever for a node with the memory a task asks for: refused, naming the
    largest node and the fix."""
    from leaderboard.execution.executors import Job, RayExecutor

    nodes = [{"CPU": 2.0, "memory": 2.0 * 2**30}, {"CPU": 1.0, "memory": 4.0 * 2**30}]
    ex = RayExecutor.__new__(RayExecutor)  # the check needs no running instance
    ex._check_feasible(Job("fits", print, num_cpus=1, memory_mb=4096), nodes)
    with pytest.raises(ValueError, match=r"largest memory: 4096 MiB.*ray start --memory"):
        ex._check_feasible(Job("big", print, num_cpus=1, memory_mb=8192), nodes)
    with pytest.raises(ValueError, match="3 CPU"):
        ex._check_feasible(Job("wide", print, num_cpus=3), nodes)
