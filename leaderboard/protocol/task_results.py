"""The typed outcome of one entry on one task: the blocks a stored record is made of.

Per (entry, task) a run produces a `TaskResult` (scored), a `FailedTask` (the submission broke
the contract or a limit), a `SkippedTask` (an earlier task of a fail-fast submission failed), or
for a trained RL run a `PolicyTaskResult` (its paired test episodes only) or a
`NotApplicableTask` (another scene); `leaderboard.protocol.results.SuiteResult` turns them into the
stored record. Means carry 95 % percentile-bootstrap CIs over reaches and seeds
(`human_models.stats.bootstrap_ci`: seeds resampled, then reaches within each seed), written
``{"mean", "ci": [lo, hi]}``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, ClassVar

import numpy as np
from numpy.typing import ArrayLike

from human_models.stats import MeanCI, bootstrap_ci
from leaderboard.protocol.commit_score import OnlineResult
from leaderboard.protocol.reliability import Reliability
from leaderboard.protocol.suites import PRIMARY_DOC, PRIMARY_SCORE
from leaderboard.trust.failures import SubmissionFailure

#: decimals of the floats in a stored record
RECORD_DIGITS = 5
#: one frame at 120 Hz (the Vicon rate of PFT), milliseconds
LATENCY_BUDGET_MS = 1000.0 / 120.0


def mean_ci(values: ArrayLike, groups: ArrayLike | None, scale: float = 1.0) -> MeanCI:
    """`bootstrap_ci` of ``values × scale`` (NaN values ignored), resampling `groups` (seeds)."""
    return bootstrap_ci(np.asarray(values, dtype=np.float64) * scale, groups)


def ci_json(ci: MeanCI) -> dict[str, Any]:
    """``{"mean", "ci": [lo, hi]}`` of a record."""
    return {"mean": ci.mean, "ci": [ci.lo, ci.hi]}


def ci_text(ci: MeanCI, unit: str = "") -> str:
    """``mean unit [lo, hi]`` with one decimal."""
    return f"{ci.mean:.1f}{unit} [{ci.lo:.1f}, {ci.hi:.1f}]"


@dataclass(frozen=True)
class FrontPoint:
    """One point of an offline accuracy–decision-time front: a commit at the first frame whose
    top probability reaches `threshold`.

    Attributes:
        threshold: top probability needed to commit.
        accuracy: % of reaches whose commit is correct (no commit counts wrong).
        decision_fraction: mean fraction of the reach (by time) at the commit (1: no commit).
        decision_time_s: mean seconds from the reach start to the commit.
    """

    threshold: float
    accuracy: float
    decision_fraction: float
    decision_time_s: float

    def as_dict(self) -> dict[str, float]:
        """The point as a record's dict."""
        return asdict(self)


@dataclass(frozen=True)
class Latency:
    """Per-update latency timed by the parent (`SandboxedPredictor.update_ms`), milliseconds.

    Attributes:
        median, p95, p99, max: statistics of the latencies (0 when there are none).
        n_updates: number of updates measured.
        budget_ms: the budget (one frame at 120 Hz).
    """

    median: float
    p95: float
    p99: float
    max: float
    n_updates: int
    budget_ms: float = LATENCY_BUDGET_MS

    @property
    def flag(self) -> bool:
        """The 95th percentile exceeds the budget."""
        return bool(self.p95 > self.budget_ms)

    @classmethod
    def of(cls, update_ms: Sequence[float]) -> Latency:
        """The statistics of the latencies `update_ms` (ms)."""
        ms = np.asarray(update_ms) if len(update_ms) else np.zeros(1)
        return cls(
            median=float(np.median(ms)),
            p95=float(np.percentile(ms, 95)),
            p99=float(np.percentile(ms, 99)),
            max=float(ms.max()),
            n_updates=len(update_ms),
        )

    def as_dict(self) -> dict[str, Any]:
        """The ``latency_ms`` block of a record."""
        return {**asdict(self), "flag": self.flag}


@dataclass(frozen=True)
class PerReach:
    """Per test reach (seeds concatenated, test order): what the overall CI resamples.

    Attributes:
        seed: task seed of the reach.
        primary: primary score, %.
        m1: correct at the last frame, %.
        seen: its target has training reaches.
        target: its true target.
        person_seen: its person has training reaches (the primary protocol scores the unseen
            people's reaches when the test has any).
    """

    seed: tuple[int, ...]
    primary: tuple[float, ...]
    m1: tuple[float, ...]
    seen: tuple[bool, ...]
    target: tuple[int, ...]
    person_seen: tuple[bool, ...]

    def as_dict(self) -> dict[str, list[Any]]:
        """The ``per_reach`` block of a record."""
        return {k: list(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class TaskResult:
    """A predictor scored on every seed of one task.

    Attributes:
        task, layout: task name and the data's layout name.
        n_targets: targets of the layout (K).
        seeds: the task seeds.
        predictor_info: what the sandbox reported (name, class, config, uses_label).
        fit_s: seconds of ``fit`` per seed (timed by the parent).
        wall_s: seconds of the whole task; phases_s: per phase (prepare, start, fit, offline,
            online).
        primary, m1, m2, nll, brier: per-reach means with CIs (%, except NLL and Brier) over
            the primary protocol's reaches (the unseen people's, when people are held out).
        m4: accuracy at 20/40/60/80 % of the reach (keys ``"20%"``...), %.
        latency: update latency.
        curve_grid, curve_time, curve_distance: every 5th point of the accuracy curves (%).
        front_offline: the offline accuracy–decision-time front; front_auc: the area under it
            (`leaderboard.protocol.scoring.front_auc`, %).
        per_reach: per-reach values.
        primary_seen, primary_unseen: primary score on reaches to targets with / without
            training reaches (only when the test has both).
        primary_seen_people: primary score on the seen people's test reaches (when people are
            held out).
        forecast: mean MPJPE and FDE (metres) of the forecasts, when the predictor makes any.
        reliability: the reliability diagram and ECE of the primary protocol's test frames.
        online: the online part (None when not run).
        online_note: why the online part is missing or partial.
    """

    status: ClassVar[str] = "ok"

    task: str
    layout: str
    n_targets: int
    seeds: tuple[int, ...]
    predictor_info: dict[str, Any]
    fit_s: tuple[float, ...]
    wall_s: float
    phases_s: dict[str, float]
    primary: MeanCI
    m1: MeanCI
    m2: MeanCI
    m4: dict[str, MeanCI]
    nll: MeanCI
    brier: MeanCI
    latency: Latency
    curve_grid: np.ndarray
    curve_time: np.ndarray
    curve_distance: np.ndarray
    front_offline: tuple[FrontPoint, ...]
    front_auc: float
    per_reach: PerReach
    primary_seen_people: MeanCI | None = None
    primary_seen: MeanCI | None = None
    primary_unseen: MeanCI | None = None
    forecast: dict[str, float] | None = None
    reliability: Reliability | None = None
    online: OnlineResult | None = None
    online_note: str | None = None

    @property
    def n_reaches(self) -> int:
        """Test reaches over all seeds."""
        return len(self.per_reach.seed)

    def __repr__(self) -> str:
        """One line: the task, its size and the headline scores (no per-reach values)."""
        online = "" if self.online is None else f", commit score {ci_text(self.online.score)}"
        return (
            f"TaskResult({self.task!r} on {self.layout!r}: {len(self.seeds)} seeds, "
            f"{self.n_reaches} reaches, primary {ci_text(self.primary, ' %')}, "
            f"M1 {self.m1.mean:.1f} %, NLL {self.nll.mean:.3f}, Brier {self.brier.mean:.3f}, "
            f"front AUC {self.front_auc:.1f} %, latency p95 {self.latency.p95:.3g} ms{online}; "
            f"curves {np.shape(self.curve_time)})"
        )

    def as_dict(self) -> dict[str, Any]:
        """The task block of a record (before rounding)."""
        d: dict[str, Any] = {
            "status": self.status,
            "task": self.task,
            "layout": self.layout,
            "n_targets": self.n_targets,
            "n_reaches": self.n_reaches,
            "seeds": list(self.seeds),
            "predictor_info": self.predictor_info,
            "fit_s": list(self.fit_s),
            "wall_s": self.wall_s,
            "phases_s": self.phases_s,
            "primary": {"name": PRIMARY_SCORE, "doc": PRIMARY_DOC, **ci_json(self.primary)},
            "m1": ci_json(self.m1),
            "m2": ci_json(self.m2),
            "m4": {k: ci_json(v) for k, v in self.m4.items()},
            "nll": ci_json(self.nll),
            "brier": ci_json(self.brier),
            "latency_ms": self.latency.as_dict(),
            "curve_grid": self.curve_grid,
            "curve_time": self.curve_time,
            "curve_distance": self.curve_distance,
            "front_offline": [p.as_dict() for p in self.front_offline],
            "front_auc": self.front_auc,
            "per_reach": self.per_reach.as_dict(),
        }
        if self.primary_seen_people is not None:
            d["primary_seen_people"] = ci_json(self.primary_seen_people)
        if self.primary_seen is not None and self.primary_unseen is not None:
            d["primary_seen"] = ci_json(self.primary_seen)
            d["primary_unseen"] = ci_json(self.primary_unseen)
        if self.forecast is not None:
            d["forecast"] = dict(self.forecast)
        if self.reliability is not None:
            d["reliability"] = self.reliability.as_dict()
        if self.online is not None:
            d["online"] = self.online.as_dict()
        if self.online_note:
            d["online_note"] = self.online_note
        return d


@dataclass(frozen=True)
class FailedTask:
    """A task the predictor failed (`failure` says why and what to fix)."""

    status: ClassVar[str] = "failed"

    task: str
    layout: str
    seed: int
    failure: SubmissionFailure
    predictor_info: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0

    def __repr__(self) -> str:
        """One line: the task, the seed and the failure (``[cause] detail. Fix: fix``)."""
        where = f"{self.task!r} on {self.layout!r}, seed {self.seed}"
        return f"FailedTask({where}: {self.failure.message})"

    def as_dict(self) -> dict[str, Any]:
        """The task block of a record (``wall_s`` in seconds, 3 decimals)."""
        return {
            "status": self.status,
            "task": self.task,
            "layout": self.layout,
            "seed": self.seed,
            "failure": self.failure.to_dict(),
            "message": self.failure.message,
            "predictor_info": self.predictor_info,
            "wall_s": round(self.wall_s, 3),
        }


@dataclass(frozen=True)
class SkippedTask:
    """A task not run because an earlier task of the same fail-fast submission failed."""

    status: ClassVar[str] = "skipped"
    _WHY: ClassVar[str] = "not run: an earlier task of this submission failed"

    task: str
    layout: str

    def as_dict(self) -> dict[str, Any]:
        """The task block of a record."""
        return {
            "status": self.status,
            "task": self.task,
            "layout": self.layout,
            "failure": {"cause": "skipped", "detail": self._WHY, "fix": "fix the earlier failure"},
            "message": self._WHY,
        }


@dataclass(frozen=True)
class PolicyTaskResult:
    """A trained policy scored on every seed of one task (online part only).

    Attributes:
        task, layout: task name and layout; n_targets: K; seeds: the task seeds.
        predictor_info: the run (`leaderboard.execution.policy_entry.run_info`) and the jail's
            isolation.
        wall_s: seconds of the task; phases_s: per phase (prepare, start, online).
        online: the paired test episodes and the commit score (``rules`` empty).
    """

    status: ClassVar[str] = "ok"
    kind: ClassVar[str] = "policy"

    task: str
    layout: str
    n_targets: int
    seeds: tuple[int, ...]
    predictor_info: dict[str, Any]
    wall_s: float
    phases_s: dict[str, float]
    online: Any  # leaderboard.protocol.commit_score.OnlineResult

    def as_dict(self) -> dict[str, Any]:
        """The task block of a record: no offline fields, the predictors' ``online`` block."""
        return {
            "status": self.status,
            "kind": self.kind,
            "task": self.task,
            "layout": self.layout,
            "n_targets": self.n_targets,
            "seeds": list(self.seeds),
            "predictor_info": self.predictor_info,
            "wall_s": self.wall_s,
            "phases_s": self.phases_s,
            "online": self.online.as_dict(),
        }


@dataclass(frozen=True)
class NotApplicableTask:
    """A task the run cannot act on (another scene, or no online part): skipped, not failed."""

    status: ClassVar[str] = "skipped"
    kind: ClassVar[str] = "policy"

    task: str
    layout: str
    reason: str
    predictor_info: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        """The task block of a record."""
        fix = "submit a run trained on this task's scene to score it here"
        return {
            "status": self.status,
            "kind": self.kind,
            "task": self.task,
            "layout": self.layout,
            "failure": {"cause": "not_applicable", "detail": self.reason, "fix": fix},
            "message": f"not applicable: {self.reason}",
            "predictor_info": self.predictor_info,
        }


TaskOutcome = TaskResult | FailedTask | SkippedTask | PolicyTaskResult | NotApplicableTask
