"""Run predictors on a suite: fit on each task's training split, score offline and online.

For every (predictor, task, seed) `run_task`

1. gets the task's data (`leaderboard.data.prepare_task`: observations, the split into fitted,
   validation and test reaches, priors; the labels stay in this process);
2. starts the predictor in a sandbox (`leaderboard.sandbox`), sends it the fitted part and fits
   it there;
3. streams the validation reaches and tunes its commit rule on them (`leaderboard.tuning`);
4. only then streams the test reaches and scores them offline with
   `leaderboard.offline.evaluate_offline` on the sandbox handle (the update latency is the one
   the parent timed, never the child's own clock), reading the accuracy–decision-time front off
   the streamed beliefs (`leaderboard.scoring`);
5. runs the tuned rule on the paired test episodes in the task's env (`leaderboard.online`);

then pools the seeds into a `TaskResult` (`leaderboard.scoring.task_result`), or returns a
`FailedTask` when the submission breaks the contract or a limit. One seed of one entry on one
task is a *cell* (`run_seed_cell`, `leaderboard.cells`); `assemble_task` pools a task's cells.
With a `Seal` (an official run) the data of every seed comes from hidden seeds
(`leaderboard.data`); the seal stays in this process and never reaches a sandbox, and a
worker receives only the hidden seeds of its cell (`leaderboard.cells.CellSeal`). `run_suite`
runs every cell on an executor (`leaderboard.executors`: this process, a process pool or
Ray), skipping the cells a `CellCache` holds, and returns one record per entry
(`leaderboard.results.SuiteResult.to_record`).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from baselines.base import frames_of
from human_models.data import ReachDataset
from leaderboard.data import prepare_task
from leaderboard.entries import Entry
from leaderboard.failures import SubmissionFailure
from leaderboard.offline import OfflineResult, PredictorError, evaluate_offline
from leaderboard.online import POLICY, ReplayOrLive, paired_episodes
from leaderboard.results import FailedTask, SkippedTask, SuiteResult, TaskOutcome
from leaderboard.sandbox import FactorySpec, Limits, SandboxedPredictor
from leaderboard.scoring import FORECAST_STRIDE, SeedScores, forecast_errors, front, task_result
from leaderboard.seal import Seal, protect_process
from leaderboard.suites import Suite, Task
from leaderboard.tuning import TunedRule, tune_rule

if TYPE_CHECKING:
    from leaderboard.cells import Cell, CellCache
    from leaderboard.executors import Executor, Job

#: the phases of a task whose seconds a result records
PHASES: tuple[str, ...] = ("prepare", "start", "fit", "tune", "offline", "online")

#: this process's warm sandbox for the built-in predictors (spawned once, reused per task)
_WARM: dict[str, SandboxedPredictor] = {}


def _sandbox_for(entry: Entry, spec: FactorySpec, limits: Limits) -> SandboxedPredictor:
    """A started sandbox for `spec`: submissions always get a fresh child process; built-ins
    (trusted code) share one warm child per process, which saves the interpreter start and the
    imports per task (the dominant cost of the quick suite on a loaded machine)."""
    if entry.kind != "builtin":
        return SandboxedPredictor(spec, limits, allow_label=False).start()
    sb = _WARM.get("builtin")
    if sb is not None and sb.alive:
        return sb.rebuild(spec, limits)
    sb = SandboxedPredictor(spec, limits, allow_label=True).start()
    _WARM["builtin"] = sb
    return sb


def close_warm() -> None:
    """Stop this process's warm sandbox (`run_suite` does it at the end)."""
    for sb in _WARM.values():
        sb.close()
    _WARM.clear()


class _Stopwatch:
    """Seconds spent per phase (`PHASES`)."""

    def __init__(self) -> None:
        self.phases = dict.fromkeys(PHASES, 0.0)
        self.restart()

    def restart(self) -> None:
        self._t = time.monotonic()

    def lap(self, phase: str) -> None:
        now = time.monotonic()
        self.phases[phase] += now - self._t
        self._t = now


def _offline(sb: SandboxedPredictor, reaches: ReachDataset, priors: Any) -> OfflineResult:
    """`evaluate_offline` on the sandbox; a contract break is a `SubmissionFailure` (the
    sandbox's own, or one of the cause `PredictorError` names)."""
    try:
        return evaluate_offline(sb, reaches, priors=priors, pass_start=True)
    except PredictorError as exc:
        if isinstance(exc.__cause__, SubmissionFailure):
            raise exc.__cause__ from None
        raise SubmissionFailure(exc.cause, str(exc)) from None


def _stream(
    sb: SandboxedPredictor, entry: Entry, reaches: ReachDataset, priors: Any
) -> tuple[OfflineResult, list[np.ndarray]]:
    """Stream `reaches` (prefetched for a built-in): the offline result and the beliefs."""
    if entry.kind == "builtin":  # trusted code: one message per reach (see prefetch)
        sb.prefetch([frames_of(tr) for tr in reaches])
    before = len(sb.traces)
    off = _offline(sb, reaches, priors)
    return off, [np.asarray(tr) for tr in sb.traces[before:]]


def _tuned_online(
    scores: SeedScores, sb: SandboxedPredictor, task: Task, tuned: TunedRule,
    traces: list[np.ndarray], seal: Seal | None,
) -> None:  # fmt: skip
    """The seed's paired test episodes under the tuned rule; a failure of the harness (not of
    the submission) is recorded as a note and the offline scores stand."""
    from baselines.wrappers import ThresholdCommit

    pred = ReplayOrLive(sb, traces, scores.data.test)

    def policy_for(i: int) -> ThresholdCommit:
        pred.expect(i)
        return ThresholdCommit.from_rule(pred, tuned.rule)

    try:
        scores.episodes = paired_episodes(task, scores.data, scores.seed, seal, policy_for)
        scores.policy = POLICY
        scores.rule = tuned.as_dict()
    except SubmissionFailure:
        raise
    except Exception as exc:
        scores.online_note = f"online part failed: {exc!r}"


def _run_seed(
    sb: SandboxedPredictor, entry: Entry, task: Task, seed: int, clock: _Stopwatch, online: bool,
    seal: Seal | None,
) -> SeedScores:  # fmt: skip
    """Fit on the seed's training part, tune the commit rule on its validation part, then
    (and only then) stream the test reaches and run the paired test episodes."""
    data = prepare_task(task, seed, seal)  # cached: prepared (and timed) by `run_task`
    run_online = online and task.online.n_episodes > 0 and task.data is None
    clock.lap("start")
    sb.fit(data.train)
    clock.lap("fit")
    tuned = None
    if run_online:
        _, val_traces = _stream(sb, entry, data.val, data.val_priors)
        tuned = tune_rule(sb, task, data, seed, val_traces)
        clock.lap("tune")
    n_val_updates = len(sb.update_ms)
    off, traces = _stream(sb, entry, data.test, data.priors)
    forecasts = [f[::FORECAST_STRIDE] for f in sb.forecasts[-len(data.test) :]]
    scores = SeedScores(
        seed=seed,
        data=data,
        offline=off,
        front=front(traces, data.test),
        update_ms=list(sb.update_ms[n_val_updates:]),
        fit_s=sb.fit_s,
        forecast=forecast_errors(forecasts, data.test_truth, FORECAST_STRIDE),
    )
    sb.forecasts.clear()
    clock.lap("offline")
    if tuned is not None:
        _tuned_online(scores, sb, task, tuned, traces, seal)
        clock.lap("online")
    return scores


def _sandbox_info(sb: SandboxedPredictor) -> dict[str, Any]:
    """What the sandbox reported, plus which parts of its jail held (``isolation``)."""
    return {**sb.info, "isolation": dict(getattr(sb, "isolation", None) or {})}


@dataclass
class SeedCell:
    """What the cell of one (entry, task, seed) produced (`leaderboard.cells`).

    Attributes:
        seed: the task seed.
        scores: the seed's scores with their data reduced to what pooling reads
            (`leaderboard.cells.CellData`); None when the seed failed.
        failure: why the seed failed (the submission's or the harness's), else None.
        info: what the sandbox reported (`_sandbox_info`).
        phases: seconds per phase (`PHASES`).
        wall_s: the cell's wall time, seconds (data preparation included).
        layout: the seed's test layout.
    """

    seed: int
    scores: SeedScores | None
    failure: SubmissionFailure | None
    info: dict[str, Any]
    phases: dict[str, float]
    wall_s: float
    layout: Any = None

    @property
    def status(self) -> str:
        """``ok`` or ``failed`` (what the cell cache keeps: ``ok`` only)."""
        return "ok" if self.failure is None else "failed"


def run_seed_cell(
    entry: Entry, task: Task, seed: int, *, online: bool = True, seal: Seal | None = None,
    budget_s: float | None = None,
) -> SeedCell:  # fmt: skip
    """One seed of `entry` on `task` in a sandbox limited to `budget_s` (default the task's
    budget) and ``task.memory_mb``: fit, tune, stream, score, paired episodes."""
    from leaderboard.cells import CellData

    t_start = time.monotonic()
    spec = entry.spec_for(task)
    clock = _Stopwatch()
    data = prepare_task(task, seed, seal)
    clock.lap("prepare")
    left = (task.time_budget_s if budget_s is None else budget_s) - (time.monotonic() - t_start)
    info: dict[str, Any] = {}
    if left <= 0:
        f = SubmissionFailure("timeout", f"{spec.target} used the task's whole time budget of "
                              f"{task.time_budget_s:g} s before seed {seed}")  # fmt: skip
        return SeedCell(seed, None, f, info, clock.phases, time.monotonic() - t_start)
    sb: SandboxedPredictor | None = None
    try:
        sb = _sandbox_for(entry, spec, Limits(left, task.memory_mb))
        info = _sandbox_info(sb)
        scores = _run_seed(sb, entry, task, seed, clock, online, seal)
    except Exception as exc:
        f = exc if isinstance(exc, SubmissionFailure) else _harness_failure(exc)
        return SeedCell(seed, None, f, info, clock.phases, time.monotonic() - t_start)
    finally:
        if sb is not None and (entry.kind != "builtin" or not sb.alive):
            sb.close()
    light = dataclasses.replace(scores, data=CellData.of(data))
    return SeedCell(seed, light, None, info, clock.phases, time.monotonic() - t_start,
                    data.test.layout)  # fmt: skip


def assemble_task(entry: Entry, task: Task, cells: Sequence[SeedCell]) -> TaskOutcome:
    """The task's result from its seed cells (in the order of ``task.seeds``): the first failed
    seed's `FailedTask`; a `FailedTask` (timeout) when the seeds' summed wall time exceeds the
    task's budget (it covers every seed); else the seeds pooled (`scoring.task_result`)."""
    wall, phases = 0.0, dict.fromkeys(PHASES, 0.0)
    for c in cells:
        wall += c.wall_s
        for k, v in c.phases.items():
            phases[k] += v
        if c.failure is not None:
            return FailedTask(task.name, task.layout, c.seed, c.failure, c.info, wall)
        if wall > task.time_budget_s:
            f = SubmissionFailure("timeout", f"{entry.spec.target} used {wall:.1f} s by the "
                                  f"end of seed {c.seed}, more than the task's time budget of "
                                  f"{task.time_budget_s:g} s (it covers every seed)")  # fmt: skip
            return FailedTask(task.name, task.layout, c.seed, f, c.info, wall)
    runs = [c.scores for c in cells if c.scores is not None]
    return task_result(task, runs, layout=cells[0].layout, predictor_info=cells[-1].info,
                       wall_s=wall, phases_s=phases)  # fmt: skip


def run_task(
    entry: Entry, task: Task, *, online: bool = True, seal: Seal | None = None
) -> TaskOutcome:
    """Fit and score `entry` on every seed of `task` (hidden seeds with `seal`) in this process,
    seed after seed (each seed's sandbox gets what is left of the time budget): a
    `TaskResult`, or a `FailedTask` with the failure record."""
    if entry.kind == "policy":
        return _policy_task(entry, task, online, seal)
    cells: list[SeedCell] = []
    for seed in task.seeds:
        left = task.time_budget_s - sum(c.wall_s for c in cells)
        cells.append(run_seed_cell(entry, task, seed, online=online, seal=seal, budget_s=left))
        if cells[-1].failure is not None:
            break
    return assemble_task(entry, task, cells)


def _policy_task(entry: Entry, task: Task, online: bool, seal: Seal | None) -> Any:
    """A trained RL run's task: the online part only (`leaderboard.policy_sandbox`)."""
    from leaderboard.policy_sandbox import run_policy_task

    return run_policy_task(entry, task, online=online, seal=seal)


def _harness_failure(exc: Exception) -> SubmissionFailure:
    """A problem of the harness, recorded rather than hiding the other rows."""
    return SubmissionFailure("crash", f"harness error: {exc!r}\n{traceback.format_exc()}")


# -- suites ---------------------------------------------------------------------------------------


def _guard(seal: Seal | None) -> None:
    """In a process that holds `seal`: make it non-dumpable (`protect_process`) and hide the
    secret's file from every sandbox it starts (`leaderboard.jail.hide`)."""
    if seal is None:
        return
    from leaderboard.jail import hide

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

    from leaderboard.child import die_with_parent
    from leaderboard.jail import hide

    die_with_parent()
    if sealed:
        protect_process()
    for path in (*files, *_ray_session_dirs()):
        hide(path)
    util.Finalize(None, close_warm, exitpriority=10)
    atexit.register(close_warm)


def _cell_job(
    e: dict[str, Any], t: dict[str, Any], seed: int | None, online: bool, seal: Seal | None,
    paths: tuple[str, ...],
) -> Any:  # fmt: skip
    """Executor job: one cell (`leaderboard.cells`); `seal` is a `CellSeal` (or None), `paths`
    the driver's import path (a submission imports in the sandbox as it would locally)."""
    sys.path.extend(p for p in paths if p not in sys.path)
    entry, task = Entry.from_dict(e), Task.from_dict(t)
    if seed is None:
        return _policy_task(entry, task, online, seal)
    return run_seed_cell(entry, task, seed, online=online, seal=seal)


def _crashed(cell: Cell, exc: BaseException) -> Any:
    """The result of a cell whose worker died (or whose job raised outside the harness)."""
    f = SubmissionFailure("crash", f"worker process failed: {exc!r}")
    if cell.seed is None:
        return FailedTask(cell.task.name, cell.task.layout, -1, f)
    return SeedCell(cell.seed, None, f, {}, dict.fromkeys(PHASES, 0.0), 0.0)


def _job(i: int, cell: Cell, online: bool, seal: Seal | None) -> Job:
    """The executor job of cell `i`: one CPU and the task's memory; a sealed run sends the
    cell's `CellSeal` (inline task arguments under Ray, never a shared object)."""
    from leaderboard.cells import CellSeal
    from leaderboard.executors import Job

    cs = None if seal is None else CellSeal.of(seal, cell.seeds)
    paths = tuple(os.path.abspath(p or ".") for p in sys.path)
    args = (cell.entry.to_dict(), cell.task.to_dict(), cell.seed, online, cs, paths)
    return Job(str(i), _cell_job, args, num_cpus=1.0, memory_mb=cell.task.memory_mb)


def _run_cells(
    cells: list[Cell], done: dict[int, Any], ex: Executor, online: bool, fail_fast: bool,
    seal: Seal | None, cache: CellCache | None, tick: Callable[[Cell], None],
) -> None:  # fmt: skip
    """Run the cells not in `done` on `ex`, storing each result in `done` (and each finished
    cell in `cache` as soon as it is back); with `fail_fast`, an entry's first failed cell
    drops its cells that have not started."""
    jobs = [_job(i, c, online, seal) for i, c in enumerate(cells) if i not in done]
    for job, result in ex.run(jobs):
        cell = cells[int(job.key)]
        if isinstance(result, BaseException):
            result = _crashed(cell, result)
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
        if cells[idx[0]].seed is None:
            out[key] = got[0] if got else SkippedTask(task.name, task.layout)
        elif len(got) < len(idx) and all(g.failure is None for g in got):
            out[key] = SkippedTask(task.name, task.layout)
        else:
            out[key] = assemble_task(entry, task, got)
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
    `leaderboard.store`).

    The run is a set of cells (`leaderboard.cells`: one per entry, task and seed) run by
    `backend` (`leaderboard.executors`): ``local`` runs them in this process (``workers ==
    1``) or in a spawn-context pool of `workers` processes, ``ray`` as Ray tasks (a new local
    instance with `workers` CPUs when more than one, or the cluster at `address`). With
    `cache`, finished cells are read from it and new ones written to it, so a killed run
    resumes. With `fail_fast`, an entry's first failed cell ends it (its tasks that did not run
    are recorded as skipped). With `seal` (`leaderboard.seal.load_seal`) every task runs on its
    hidden test set and the records say ``sealed: true``; a cell gets the hidden seeds of its
    own seeds only (`leaderboard.cells.CellSeal`), never the seal's key."""
    from leaderboard.cells import make_cells
    from leaderboard.executors import make_executor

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

        bar = tqdm(total=len(cells), initial=len(done), desc=f"{suite.name} suite", unit="cell",
                   file=sys.stderr)  # fmt: skip

    def tick(c: Cell) -> None:
        if bar is not None:
            bar.set_postfix_str(c.label)
            bar.update(1)

    files = tuple(seal.files) if seal is not None else ()
    try:
        ex = make_executor(backend, workers=workers, address=address, setup=_worker_setup,
                           setup_args=(seal is not None, files))  # fmt: skip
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
