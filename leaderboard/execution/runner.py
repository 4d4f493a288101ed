"""Run entries on a suite: every cell on an executor, each task assembled from its cells.

A run is a set of cells (`leaderboard.execution.cells`): one per entry, task and task seed (one per
task for a trained RL run). A cell runs behind its entry's handle
(`leaderboard.execution.handles.handle_of`: `leaderboard.execution.predictor_cell` for a built-in or
a submission, `leaderboard.execution.policy_sandbox` for a policy), which also assembles a task's
outcome from its cells. With a `Seal` (an official run) the data of every seed comes from hidden
seeds (`leaderboard.protocol.data`); the seal stays in this process and never reaches a sandbox, and
a worker receives only the hidden seeds of its cell (`leaderboard.execution.cells.CellSeal`).
`run_suite` runs every cell on an executor (`leaderboard.execution.executors`: this process, a
process pool or Ray), skipping the cells a `CellCache` holds, and returns one record per entry
(`leaderboard.protocol.results.SuiteResult.to_record`).
"""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

from leaderboard.execution.entries import Entry
from leaderboard.execution.handles import handle_of
from leaderboard.execution.predictor_cell import close_warm
from leaderboard.protocol.results import SuiteResult
from leaderboard.protocol.suites import Suite, Task
from leaderboard.protocol.task_results import TaskOutcome
from leaderboard.trust.seal import Seal, protect_process

if TYPE_CHECKING:
    from leaderboard.execution.cells import Cell, CellCache
    from leaderboard.execution.executors import Executor, Job


def run_task(
    entry: Entry, task: Task, *, online: bool = True, seal: Seal | None = None
) -> TaskOutcome:
    """Fit and score `entry` on every seed of `task` (hidden seeds with `seal`) in this process,
    seed after seed (each seed's sandbox gets what is left of the time budget): a
    `TaskResult`, or a `FailedTask` with the failure record."""
    return handle_of(entry).run_task(task, online=online, seal=seal)


# -- suites ---------------------------------------------------------------------------------------


def _guard(seal: Seal | None) -> None:
    """In a process that holds `seal`: make it non-dumpable (`protect_process`) and hide the
    secret's file from every sandbox it starts (`leaderboard.trust.jail.hide`)."""
    if seal is None:
        return
    from leaderboard.trust.jail import hide

    protect_process()
    for path in seal.files:
        hide(path)


def _ray_session_dirs() -> tuple[str, ...]:
    """In a Ray worker: the node's session folder (its sockets and logs) and Ray's temporary
    folder, to be hidden from sandboxes; elsewhere none."""
    mod = sys.modules.get("ray")
    try:
        session = mod._private.worker.global_worker.node.get_session_dir_path()  # type: ignore
    except Exception:
        return ()
    root = os.path.dirname(session)  # Ray's temporary folder (every session of the machine)
    keep = {"/", os.path.realpath(tempfile.gettempdir()), os.path.realpath(os.path.expanduser("~"))}
    return tuple(p for p in (session, root) if os.path.realpath(p) not in keep)


def _worker_setup(sealed: bool, files: tuple[str, ...]) -> None:
    """Once per pool or Ray worker: die with the parent, make the process non-dumpable when
    the run is sealed, hide the secret's files (and a Ray node's session folder) from every
    sandbox, and stop the worker's warm sandbox when it exits (a sandbox killed with its
    worker leaves its semaphores to the resource tracker, which then warns of leaks)."""
    import atexit
    from multiprocessing import util

    from leaderboard.trust.child import die_with_parent
    from leaderboard.trust.jail import hide

    die_with_parent()
    if sealed:
        protect_process()
    for path in (*files, *_ray_session_dirs()):
        hide(path)
    util.Finalize(None, close_warm, exitpriority=10)
    atexit.register(close_warm)


def _cell_job(
    e: dict[str, Any],
    t: dict[str, Any],
    seed: int | None,
    online: bool,
    seal: Seal | None,
    paths: tuple[str, ...],
) -> Any:
    """Executor job: one cell (`leaderboard.execution.cells`); `seal` is a `CellSeal` (or None),
    `paths`
    the driver's import path (a submission imports in the sandbox as it would locally)."""
    sys.path.extend(p for p in paths if p not in sys.path)
    entry, task = Entry.from_dict(e), Task.from_dict(t)
    return handle_of(entry).run(task, seed, online=online, seal=seal)


def _job(i: int, cell: Cell, online: bool, seal: Seal | None) -> Job:
    """The executor job of cell `i`: one CPU and the task's memory; a sealed run sends the
    cell's `CellSeal` (inline task arguments under Ray, never a shared object)."""
    from leaderboard.execution.cells import CellSeal
    from leaderboard.execution.executors import Job

    cs = None if seal is None else CellSeal.of(seal, cell.seeds)
    paths = tuple(os.path.abspath(p or ".") for p in sys.path)
    args = (cell.entry.to_dict(), cell.task.to_dict(), cell.seed, online, cs, paths)
    return Job(str(i), _cell_job, args, num_cpus=1.0, memory_mb=cell.task.memory_mb)


def _run_cells(
    cells: list[Cell],
    done: dict[int, Any],
    ex: Executor,
    online: bool,
    fail_fast: bool,
    seal: Seal | None,
    cache: CellCache | None,
    tick: Callable[[Cell], None],
) -> None:
    """Run the cells not in `done` on `ex`, storing each result in `done` (and each finished
    cell in `cache` as soon as it is back); with `fail_fast`, an entry's first failed cell
    drops its cells that have not started."""
    jobs = [_job(i, c, online, seal) for i, c in enumerate(cells) if i not in done]
    for job, result in ex.run(jobs):
        cell = cells[int(job.key)]
        if isinstance(result, BaseException):
            result = handle_of(cell.entry).crashed(cell.task, cell.seed, result)
        done[int(job.key)] = result
        if result.status == "ok" and cache is not None:
            cache.put(cell, result)
        elif result.status != "ok" and fail_fast:
            same = [j.key for j in jobs if cells[int(j.key)].entry.name == cell.entry.name]
            for key in ex.cancel(same):
                tick(cells[int(key)])
        tick(cell)


Outcomes = dict[tuple[str, str], TaskOutcome]


def _outcomes(cells: list[Cell], done: dict[int, Any]) -> Outcomes:
    """Each (entry, task)'s outcome from its cells: assembled (`assemble_task`), or skipped
    when a cell of it did not run (dropped after a failure of its entry)."""
    groups: dict[tuple[str, str], list[int]] = {}
    for i, c in enumerate(cells):
        groups.setdefault((c.entry.name, c.task.name), []).append(i)
    out: Outcomes = {}
    for key, idx in groups.items():
        entry, task = cells[idx[0]].entry, cells[idx[0]].task
        got = [done[i] for i in idx if i in done]
        out[key] = handle_of(entry).assemble(task, got, complete=len(got) == len(idx))
    return out


def run_suite(
    entries: Sequence[Entry],
    suite: Suite,
    *,
    workers: int = 1,
    progress: bool = True,
    online: bool = True,
    command: str = "",
    fail_fast: bool = False,
    seal: Seal | None = None,
    backend: str = "local",
    address: str | None = None,
    cache: CellCache | None = None,
) -> list[dict[str, Any]]:
    """Score every entry on every task of `suite`; one result record per entry (the format of
    `leaderboard.protocol.store`).

    The run is a set of cells (`leaderboard.execution.cells`: one per entry, task and seed) run by
    `backend` (`leaderboard.execution.executors`): ``local`` runs them in this process (``workers ==
    1``) or in a spawn-context pool of `workers` processes, ``ray`` as Ray tasks (a new local
    instance with `workers` CPUs when more than one, or the cluster at `address`). With `cache`,
    finished cells are read from it and new ones written to it, so a killed run resumes. With
    `fail_fast`, an entry's first failed cell ends it (its tasks that did not run are recorded as
    skipped). With `seal` (`leaderboard.trust.seal.load_seal`) every task runs on its hidden test
    set and the records say ``sealed: true``; a cell gets the hidden seeds of its
    own seeds only (`leaderboard.execution.cells.CellSeal`), never the seal's key."""
    from leaderboard.execution.cells import make_cells
    from leaderboard.execution.executors import make_executor

    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    _guard(seal)
    cells = make_cells(entries, suite, online=online, seal=seal)
    done: dict[int, Any] = {}
    if cache is not None:
        done = {i: v for i, c in enumerate(cells) if (v := cache.get(c)) is not None}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=len(cells),
            initial=len(done),
            desc=f"{suite.name} suite",
            unit="cell",
            file=sys.stderr,
        )

    def tick(c: Cell) -> None:
        if bar is not None:
            bar.set_postfix_str(c.label)
            bar.update(1)

    files = tuple(seal.files) if seal is not None else ()
    try:
        ex = make_executor(
            backend,
            workers=workers,
            address=address,
            setup=_worker_setup,
            setup_args=(seal is not None, files),
        )
        try:
            _run_cells(cells, done, ex, online, fail_fast, seal, cache, tick)
        finally:
            ex.close()
    finally:
        close_warm()
        if bar is not None:
            bar.close()
    outcomes = _outcomes(cells, done)
    return [
        SuiteResult(
            e, suite, {t.name: outcomes[(e.name, t.name)] for t in suite.tasks}, command, seal=seal
        ).to_record()
        for e in entries
    ]
