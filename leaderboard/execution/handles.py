"""What a cell does with an entry of any kind, behind one small interface (`CellHandle`).

`handle_of` is the one place an entry's kind picks its code: a predictor (a built-in or a
submission: `leaderboard.execution.predictor_cell`, one cell per task seed) or a trained RL run
(`leaderboard.execution.policy_sandbox`, one cell per task: the online part only). The runner and
the executors call the handle and never ask an entry what kind it is.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, Protocol

from leaderboard.execution.entries import Entry
from leaderboard.protocol.suites import Task
from leaderboard.protocol.task_results import FailedTask, SkippedTask, TaskOutcome
from leaderboard.trust.failures import SubmissionFailure
from leaderboard.trust.seal import Seal


class CellHandle(Protocol):
    """An entry as the runner sees it."""

    entry: Entry

    def run(self, task: Task, seed: int | None, *, online: bool, seal: Seal | None) -> Any:
        """The result of one cell (`Entry.cell_seeds` lists a task's cells)."""
        ...

    def assemble(self, task: Task, results: Sequence[Any], complete: bool) -> TaskOutcome:
        """The task's outcome from the results of its cells that ran (`complete`: all did)."""
        ...

    def crashed(self, task: Task, seed: int | None, exc: BaseException) -> Any:
        """The result of a cell whose worker died (or whose job raised outside the harness)."""
        ...

    def run_task(self, task: Task, *, online: bool, seal: Seal | None) -> TaskOutcome:
        """Every cell of `task` in this process, assembled."""
        ...


def _worker_failure(exc: BaseException) -> SubmissionFailure:
    return SubmissionFailure("crash", f"worker process failed: {exc!r}")


class PredictorHandle:
    """A built-in or a submitted predictor: one cell per task seed."""

    def __init__(self, entry: Entry) -> None:
        self.entry = entry

    def run(self, task: Task, seed: int | None, *, online: bool, seal: Seal | None) -> Any:
        from leaderboard.execution.predictor_cell import run_seed_cell

        assert seed is not None, "a predictor's cell is one task seed"
        return run_seed_cell(self.entry, task, seed, online=online, seal=seal)

    def assemble(self, task: Task, results: Sequence[Any], complete: bool) -> TaskOutcome:
        from leaderboard.execution.predictor_cell import assemble_task

        if not complete and all(r.failure is None for r in results):
            return SkippedTask(task.name, task.layout)  # dropped after a failure of its entry
        return assemble_task(self.entry, task, results)

    def crashed(self, task: Task, seed: int | None, exc: BaseException) -> Any:
        from leaderboard.execution.predictor_cell import SeedCell

        return SeedCell.failed(int(seed or 0), _worker_failure(exc))

    def run_task(self, task: Task, *, online: bool, seal: Seal | None) -> TaskOutcome:
        from leaderboard.execution.predictor_cell import run_predictor_task

        return run_predictor_task(self.entry, task, online=online, seal=seal)


class PolicyHandle:
    """A trained RL run: one cell per task, its paired test episodes only."""

    def __init__(self, entry: Entry) -> None:
        self.entry = entry

    def run(self, task: Task, seed: int | None, *, online: bool, seal: Seal | None) -> Any:
        return self.run_task(task, online=online, seal=seal)

    def assemble(self, task: Task, results: Sequence[Any], complete: bool) -> TaskOutcome:
        return results[0] if results else SkippedTask(task.name, task.layout)

    def crashed(self, task: Task, seed: int | None, exc: BaseException) -> Any:
        return FailedTask(task.name, task.layout, -1, _worker_failure(exc))

    def run_task(self, task: Task, *, online: bool, seal: Seal | None) -> TaskOutcome:
        from leaderboard.execution.policy_sandbox import run_policy_task

        return run_policy_task(self.entry, task, online=online, seal=seal)


def handle_of(entry: Entry) -> CellHandle:
    """The handle of `entry` (`Entry.kind`: ``policy`` is a run folder, else a predictor)."""
    return PolicyHandle(entry) if entry.is_policy else PredictorHandle(entry)
