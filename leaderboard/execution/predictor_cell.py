"""One predictor's cell: one seed of a built-in or a submission on one task, in a sandbox.

`run_seed_cell` prepares the seed's data (`leaderboard.protocol.data.prepare_task`: observations,
the split into fitted, validation and test reaches, priors; the labels stay in this process) and
passes it down as an argument:

1. starts the predictor in a sandbox (`leaderboard.trust.sandbox`; the built-ins, trusted code,
   share one warm child per process) and fits it on the fitted part there;
2. streams the validation reaches (`SandboxedPredictor.stream`) and tunes its commit rule on
   what came back (`leaderboard.protocol.tuning`);
3. only then streams the test reaches and scores the returned beliefs offline
   (`leaderboard.protocol.offline.score_beliefs`; the latencies are the ones the parent timed, never
   the child's own clock) and reads the accuracy–decision-time front off them
   (`leaderboard.protocol.scoring`);
4. runs the tuned rule on the paired test episodes in the task's env
   (`leaderboard.protocol.online`),
   serving the streamed beliefs while an episode replays the streamed frames.

`assemble_task` pools a task's seed cells into a `TaskResult` (`scoring.task_result`), or a
`FailedTask` when the submission broke the contract or a limit.
"""

from __future__ import annotations

import dataclasses
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from leaderboard.execution.entries import Entry
from leaderboard.protocol.data import TaskData, prepare_task
from leaderboard.protocol.offline import score_beliefs
from leaderboard.protocol.online import POLICY, ReplayOrLive, paired_episodes
from leaderboard.protocol.scoring import (
    FORECAST_STRIDE,
    SeedScores,
    forecast_errors,
    front,
    task_result,
)
from leaderboard.protocol.suites import Task
from leaderboard.protocol.task_results import FailedTask, TaskOutcome
from leaderboard.protocol.tuning import TunedRule, tune_rule
from leaderboard.trust.failures import SubmissionFailure
from leaderboard.trust.sandbox import FactorySpec, Limits, SandboxedPredictor, Stream
from leaderboard.trust.seal import Seal

#: the phases of a task whose seconds a result records
PHASES: tuple[str, ...] = ("prepare", "start", "fit", "tune", "offline", "online")

#: this process's warm sandbox for the built-in predictors (spawned once, reused per task)
_WARM: dict[str, SandboxedPredictor] = {}


def _open(entry: Entry, spec: FactorySpec, limits: Limits) -> SandboxedPredictor:
    """A started sandbox for `spec`: a submission always gets a fresh child process; the
    built-ins (trusted code) share one warm child per process, which saves the interpreter
    start and the imports per task (the dominant cost of the quick suite on a loaded machine)."""
    if not entry.trusted:
        return SandboxedPredictor(spec, limits, allow_label=False).start()
    sb = _WARM.get("builtin")
    if sb is not None and sb.alive:
        return sb.rebuild(spec, limits)
    sb = SandboxedPredictor(spec, limits, allow_label=True).start()
    _WARM["builtin"] = sb
    return sb


def _release(entry: Entry, sb: SandboxedPredictor) -> None:
    """Close `sb` unless it is the warm built-in child and still alive."""
    if not entry.trusted or not sb.alive:
        sb.close()


def close_warm() -> None:
    """Stop this process's warm sandbox (`leaderboard.execution.runner.run_suite` does it at the
    end)."""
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


def _tuned_online(
    scores: SeedScores,
    sb: SandboxedPredictor,
    task: Task,
    data: TaskData,
    tuned: TunedRule,
    test: Stream,
    seal: Seal | None,
) -> None:
    """The seed's paired test episodes under the tuned rule; a failure of the harness (not of
    the submission) is recorded as a note and the offline scores stand."""
    from baselines.wrappers import ThresholdCommit

    pred = ReplayOrLive(sb, test.beliefs, data.test)

    def policy_for(i: int) -> ThresholdCommit:
        pred.expect(i)
        return ThresholdCommit.from_rule(pred, tuned.rule, data.test.layout)

    try:
        scores.episodes = paired_episodes(task, data, scores.seed, seal, policy_for)
        scores.policy = POLICY
        scores.rule = tuned.as_dict()
    except SubmissionFailure:
        raise
    except Exception as exc:
        scores.online_note = f"online part failed: {exc!r}"


def _scores(sb: SandboxedPredictor, data: TaskData, seed: int, test: Stream) -> SeedScores:
    """The offline scores of the seed's test stream."""
    meta = {"config": sb.config.to_dict(), "pass_start": True, "priors": data.priors is not None}
    return SeedScores(
        seed=seed,
        data=data,
        offline=score_beliefs(sb.name, test.beliefs, test.latency_ms, data.test, meta=meta),
        front=front(test.beliefs, data.test),
        update_ms=[float(ms) for ms in test.all_latency_ms],
        fit_s=sb.fit_s,
        forecast=forecast_errors(
            [f[::FORECAST_STRIDE] for f in test.forecasts], data.test_truth, FORECAST_STRIDE
        ),
    )


def _run_seed(
    sb: SandboxedPredictor,
    task: Task,
    data: TaskData,
    clock: _Stopwatch,
    online: bool,
    seal: Seal | None,
    seed: int,
) -> SeedScores:
    """Fit on the seed's training part, tune the commit rule on its validation part, then
    (and only then) stream the test reaches and run the paired test episodes."""
    run_online = online and task.online.n_episodes > 0 and task.data is None
    clock.lap("start")
    sb.fit(data.train)
    clock.lap("fit")
    tuned = None
    if run_online:
        val = sb.stream(data.val, data.val_priors)
        tuned = tune_rule(sb, task, data, seed, val.beliefs)
        clock.lap("tune")
    test = sb.stream(data.test, data.priors)
    scores = _scores(sb, data, seed, test)
    clock.lap("offline")
    if tuned is not None:
        _tuned_online(scores, sb, task, data, tuned, test, seal)
        clock.lap("online")
    return scores


def _sandbox_info(sb: SandboxedPredictor, entry: Entry, task: Task) -> dict[str, Any]:
    """What the sandbox reported (`leaderboard.trust.wire.describe_fields`: name, class,
    config, uses_label), plus which parts of its jail held (``isolation``) and what a built-in's
    shipped weights were pre-trained on (``pretraining``, `Entry.pretraining`: asked here, never
    of the child)."""
    return {
        **sb.info,
        "isolation": dict(getattr(sb, "isolation", None) or {}),
        "pretraining": entry.pretraining(task),
    }


@dataclass
class SeedCell:
    """What the cell of one (entry, task, seed) produced (`leaderboard.execution.cells`).

    Attributes:
        seed: the task seed.
        scores: the seed's scores with their data reduced to what pooling reads
            (`leaderboard.execution.cells.CellData`); None when the seed failed.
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

    @classmethod
    def failed(cls, seed: int, failure: SubmissionFailure, **kw: Any) -> SeedCell:
        """A failed seed (`info`, `phases` and `wall_s` default to nothing measured)."""
        kw.setdefault("info", {})
        kw.setdefault("phases", dict.fromkeys(PHASES, 0.0))
        kw.setdefault("wall_s", 0.0)
        return cls(seed, None, failure, **kw)


def run_seed_cell(
    entry: Entry,
    task: Task,
    seed: int,
    *,
    online: bool = True,
    seal: Seal | None = None,
    budget_s: float | None = None,
) -> SeedCell:
    """One seed of `entry` on `task` in a sandbox limited to `budget_s` (default the task's
    budget) and ``task.memory_mb``: fit, tune, stream, score, paired episodes."""
    from leaderboard.execution.cells import CellData

    t_start = time.monotonic()
    spec = entry.spec_for(task)
    clock = _Stopwatch()
    data = prepare_task(task, seed, seal)
    clock.lap("prepare")
    left = (task.time_budget_s if budget_s is None else budget_s) - (time.monotonic() - t_start)
    info: dict[str, Any] = {}
    if left <= 0:
        f = SubmissionFailure(
            "timeout",
            f"{spec.target} used the task's whole time budget of {task.time_budget_s:g} s "
            f"before seed {seed}",
        )
        return SeedCell.failed(seed, f, phases=clock.phases, wall_s=time.monotonic() - t_start)
    sb: SandboxedPredictor | None = None
    try:
        sb = _open(entry, spec, Limits(left, task.memory_mb))
        info = _sandbox_info(sb, entry, task)
        scores = _run_seed(sb, task, data, clock, online, seal, seed)
    except Exception as exc:
        f = exc if isinstance(exc, SubmissionFailure) else harness_failure(exc)
        wall = time.monotonic() - t_start
        return SeedCell.failed(seed, f, info=info, phases=clock.phases, wall_s=wall)
    finally:
        if sb is not None:
            _release(entry, sb)
    light = dataclasses.replace(scores, data=CellData.of(data))
    wall = time.monotonic() - t_start
    return SeedCell(seed, light, None, info, clock.phases, wall, data.test.layout)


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
            f = SubmissionFailure(
                "timeout",
                f"{entry.spec.target} used {wall:.1f} s by the end of seed {c.seed}, more than "
                f"the task's time budget of {task.time_budget_s:g} s (it covers every seed)",
            )
            return FailedTask(task.name, task.layout, c.seed, f, c.info, wall)
    runs = [c.scores for c in cells if c.scores is not None]
    return task_result(
        task,
        runs,
        layout=cells[0].layout,
        predictor_info=cells[-1].info,
        wall_s=wall,
        phases_s=phases,
    )


def run_predictor_task(
    entry: Entry, task: Task, *, online: bool = True, seal: Seal | None = None
) -> TaskOutcome:
    """Every seed of `task` in this process, seed after seed (each seed's sandbox gets what is
    left of the time budget), assembled (`assemble_task`)."""
    cells: list[SeedCell] = []
    for seed in task.seeds:
        left = task.time_budget_s - sum(c.wall_s for c in cells)
        cells.append(run_seed_cell(entry, task, seed, online=online, seal=seal, budget_s=left))
        if cells[-1].failure is not None:
            break
    return assemble_task(entry, task, cells)


def harness_failure(exc: BaseException) -> SubmissionFailure:
    """A problem of the harness, recorded rather than hiding the other rows."""
    return SubmissionFailure("crash", f"harness error: {exc!r}\n{traceback.format_exc()}")
