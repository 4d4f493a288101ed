"""Why a submission failed: the causes, their fixes, and the exception that carries them.

Every failure of a predictor in the leaderboard — the module does not import, the factory or
``fit``/``update`` raises, a belief breaks the contract, a limit runs out, the child process
dies — is a `SubmissionFailure` whose ``cause`` (one of `FAILURE_CAUSES`) is set where it is
raised; the record shows the cause, what happened and what to change.
"""

from __future__ import annotations

from typing import Literal, get_args

from leaderboard.trust.names import terminal_text

FailureCause = Literal[
    "import",
    "factory",
    "fit",
    "reset",
    "update",
    "invalid_belief",
    "timeout",
    "memory",
    "exit",
    "interrupt",
    "os_exit",
    "protocol",
    "crash",
]
FAILURE_CAUSES: tuple[str, ...] = get_args(FailureCause)

_FIXES: dict[str, str] = {
    "import": "check the module path (package.module:factory or path/to/file.py:factory) and that "
    "the module and its dependencies import in this environment",
    "factory": "the factory must take no arguments and return an unfitted predictor with fit(), "
    "reset() and update() (see baselines.base.Predictor)",
    "fit": "fit(dataset) must accept a human_models.ReachDataset of the task's training split and "
    "return self; run `reach-leaderboard validate` to reproduce it",
    "reset": "reset(layout, *, start=None, prior=None) must accept every layout of the suite",
    "update": "update(frame) must return a baselines.Belief for every frame, including dropout "
    "frames whose hand is all-NaN (keep the previous belief then)",
    "invalid_belief": "return Belief(probs) with one finite, non-negative entry per target that "
    "sums to 1 (e.g. baselines.base.normalize_log(logp))",
    "timeout": "make fit/update faster or use a smaller configuration; the budget covers import, "
    "fit and scoring of one task",
    "memory": "reduce the memory the predictor allocates (smaller model, fewer stored frames)",
    "exit": "a predictor must not call sys.exit() or raise SystemExit; raise an exception that "
    "says what went wrong instead",
    "interrupt": "a predictor must not raise KeyboardInterrupt (nor send itself SIGINT)",
    "os_exit": "the child process exited without replying (os._exit(), exit() from C code or a "
    "library that ends the process); keep the process alive and raise an exception instead",
    "protocol": "the sandbox's byte protocol was broken (a malformed, oversized or mis-shaped "
    "message); return Belief arrays of the documented shapes and do not write to the sandbox's "
    "socket",
    "crash": "the child process died without a Python error (segfault or killed); run "
    "`reach-leaderboard validate` locally to reproduce it",
}


class SubmissionFailure(RuntimeError):
    """A submission broke the contract or a limit.

    Attributes:
        cause: one of `FAILURE_CAUSES`.
        detail: what happened (exception text, the offending value...).
        fix: what to change.
    """

    def __init__(self, cause: FailureCause | str, detail: str, fix: str | None = None) -> None:
        if cause not in FAILURE_CAUSES:
            raise ValueError(f"unknown failure cause {cause!r}; expected one of {FAILURE_CAUSES}")
        self.cause = cause
        # the child's words (exception text, its traceback) go to terminals, logs and records
        self.detail = terminal_text(detail)
        self.fix = terminal_text(fix or _FIXES[cause])
        super().__init__(self.message)

    def __reduce__(self) -> tuple[type, tuple[str, str, str]]:  # picklable across processes
        return (type(self), (self.cause, self.detail, self.fix))

    @property
    def message(self) -> str:
        """``[cause] detail. Fix: fix`` (one line per failure on the board)."""
        return f"[{self.cause}] {self.detail}. Fix: {self.fix}"

    def to_dict(self) -> dict[str, str]:
        """``{"cause", "detail", "fix"}`` (the failure record)."""
        return {"cause": self.cause, "detail": self.detail, "fix": self.fix}
