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
`FailedTask` when the submission breaks the contract or a limit. With a `Seal` (an official run)
the data of every seed comes from hidden seeds (`leaderboard.data`); the seal stays in this
process and its pool workers, never in a sandbox. `run_suite` runs every (entry,
task) unit, in a process pool when ``workers > 1``, and returns one record per entry
(`leaderboard.results.SuiteResult.to_record`).
"""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing as mp
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from typing import Any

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


def run_task(
    entry: Entry, task: Task, *, online: bool = True, seal: Seal | None = None
) -> TaskOutcome:
    """Fit and score `entry` on every seed of `task` (hidden seeds with `seal`): a
    `TaskResult`, or a `FailedTask` with the failure record (the time budget covers every
    seed)."""
    if entry.kind == "policy":
        return _policy_task(entry, task, online, seal)
    t_start = time.monotonic()
    spec = entry.spec_for(task)
    clock = _Stopwatch()
    runs: list[SeedScores] = []
    info: dict[str, Any] = {}
    for seed in task.seeds:
        clock.restart()
        prepare_task(task, seed, seal)
        clock.lap("prepare")
        left = task.time_budget_s - (time.monotonic() - t_start)
        if left <= 0:
            f = SubmissionFailure(
                "timeout",
                f"{spec.target} used the task's whole time budget of {task.time_budget_s:g} s "
                f"before seed {seed}",
            )
            return FailedTask(task.name, task.layout, seed, f, {}, time.monotonic() - t_start)
        sb: SandboxedPredictor | None = None
        try:
            sb = _sandbox_for(entry, spec, Limits(left, task.memory_mb))
            info = _sandbox_info(sb)
            runs.append(_run_seed(sb, entry, task, seed, clock, online, seal))
        except Exception as exc:
            f = exc if isinstance(exc, SubmissionFailure) else _harness_failure(exc)
            return FailedTask(task.name, task.layout, seed, f, info, time.monotonic() - t_start)
        finally:
            if sb is not None and (entry.kind != "builtin" or not sb.alive):
                sb.close()
    return task_result(
        task,
        runs,
        layout=prepare_task(task, task.seeds[0], seal).test.layout,
        predictor_info=info,
        wall_s=time.monotonic() - t_start,
        phases_s=clock.phases,
    )


def _policy_task(entry: Entry, task: Task, online: bool, seal: Seal | None) -> Any:
    """A trained RL run's task: the online part only (`leaderboard.policy_sandbox`)."""
    from leaderboard.policy_sandbox import run_policy_task

    return run_policy_task(entry, task, online=online, seal=seal)


def _harness_failure(exc: Exception) -> SubmissionFailure:
    """A problem of the harness, recorded rather than hiding the other rows."""
    return SubmissionFailure("crash", f"harness error: {exc!r}\n{traceback.format_exc()}")


# -- suites ----------------------------------------------------------------------------------------


def _guard(seal: Seal | None) -> None:
    """In a process that holds `seal`: make it non-dumpable (`protect_process`) and hide the
    secret's file from every sandbox it starts (`leaderboard.jail.hide`)."""
    if seal is None:
        return
    from leaderboard.jail import hide

    protect_process()
    for path in seal.files:
        hide(path)


def _worker_init(seal: Seal | None) -> None:
    """Process-pool initializer: die with the parent, `_guard` the seal, and stop this worker's
    warm sandbox when the worker exits (a sandbox killed with its worker leaves its semaphores
    to the resource tracker, which then warns of leaked semaphores at the end of the run)."""
    from multiprocessing import util

    from leaderboard.child import die_with_parent

    die_with_parent()
    _guard(seal)
    util.Finalize(None, close_warm, exitpriority=10)


def _unit(args: tuple[dict[str, Any], dict[str, Any], bool, Seal | None]) -> TaskOutcome:
    """Process-pool entry: one (entry, task)."""
    e, t, online, seal = args
    return run_task(Entry.from_dict(e), Task.from_dict(t), online=online, seal=seal)


Units = list[tuple[Entry, Task]]
Outcomes = dict[tuple[str, str], TaskOutcome]
Tick = Callable[[Entry, Task], None]


def _run_serial(
    units: Units, online: bool, fail_fast: bool, tick: Tick, seal: Seal | None
) -> Outcomes:
    out: Outcomes = {}
    dead: set[str] = set()
    for e, t in units:
        if e.name in dead:
            out[(e.name, t.name)] = SkippedTask(t.name, t.layout)
        else:
            out[(e.name, t.name)] = run_task(e, t, online=online, seal=seal)
            if fail_fast and out[(e.name, t.name)].status != "ok":
                dead.add(e.name)
        tick(e, t)
    return out


def _run_pool(
    units: Units, workers: int, online: bool, fail_fast: bool, tick: Tick, seal: Seal | None
) -> Outcomes:
    """The units in a spawn-context process pool; with `fail_fast`, an entry's first failure
    cancels its units that have not started (recorded as skipped)."""
    out: Outcomes = {}
    ctx = mp.get_context("spawn")
    pool = cf.ProcessPoolExecutor(
        workers, mp_context=ctx, initializer=_worker_init, initargs=(seal,)
    )
    with pool as ex:
        futs = {
            ex.submit(_unit, (e.to_dict(), t.to_dict(), online, seal)): (e, t) for e, t in units
        }
        for fut in cf.as_completed(futs):
            e, t = futs[fut]
            try:
                out[(e.name, t.name)] = fut.result()
            except cf.CancelledError:
                continue
            except Exception as exc:  # the worker died: this unit failed, the others run on
                f = SubmissionFailure("crash", f"worker process failed: {exc!r}")
                out[(e.name, t.name)] = FailedTask(t.name, t.layout, -1, f)
            else:
                if fail_fast and out[(e.name, t.name)].status != "ok":
                    for other, (e2, t2) in futs.items():
                        if e2.name == e.name and other.cancel():
                            out[(e2.name, t2.name)] = SkippedTask(t2.name, t2.layout)
                            tick(e2, t2)
            tick(e, t)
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
) -> list[dict[str, Any]]:
    """Score every entry on every task of `suite`; one result record per entry (the format of
    `leaderboard.store`). ``workers > 1`` runs (entry, task) units in a spawn-context process
    pool. With `fail_fast`, an entry's first failed task ends it (its remaining tasks are
    recorded as skipped). With `seal` (`leaderboard.seal.load_seal`) every task runs on its
    hidden test set and the records say ``sealed: true``."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    _guard(seal)
    units = [(e, t) for e in entries for t in suite.tasks]
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(units), desc=f"{suite.name} suite", unit="task", file=sys.stderr)

    def tick(e: Entry, t: Task) -> None:
        if bar is not None:
            bar.set_postfix_str(f"{e.name} / {t.name}")
            bar.update(1)

    try:
        if workers == 1:
            outcomes = _run_serial(units, online, fail_fast, tick, seal)
        else:
            outcomes = _run_pool(units, workers, online, fail_fast, tick, seal)
    finally:
        close_warm()
        if bar is not None:
            bar.close()
    return [
        SuiteResult(
            e, suite, {t.name: outcomes[(e.name, t.name)] for t in suite.tasks}, command, seal=seal
        ).to_record()
        for e in entries
    ]
