"""The one place the typed results of a run become the stored JSON record.

Per entry and suite a `SuiteResult` holds the outcome of every task
(`leaderboard.protocol.task_results`); `SuiteResult.to_record` turns it into the record of the
results store (`leaderboard.protocol.store`): plain JSON, floats rounded to `RECORD_DIGITS`
decimals, NaN written as null, with the overall scores (`overall_score`) computed from the rounded
values.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from human_models.fileio import to_jsonable
from human_models.stats import bootstrap_replicates
from leaderboard.protocol.commit_score import COMMIT_DOC, overall_commit_score
from leaderboard.protocol.suites import PRIMARY_DOC, PRIMARY_SCORE, Suite
from leaderboard.protocol.task_results import (
    RECORD_DIGITS,
    FailedTask,
    TaskOutcome,
    TaskResult,
    ci_text,
)
from leaderboard.trust.seal import Seal

if TYPE_CHECKING:
    from leaderboard.execution.entries import Entry

RESULT_SCHEMA = "reach-envs/leaderboard-result"
RESULT_SCHEMA_VERSION = 1
#: record fields that hold wall-clock measurements, dates or the machine, and the signature
#: over them: the only ones two runs of the same code, suite and seeds may differ in
TIMING_FIELDS = frozenset(
    {"wall_s", "phases_s", "fit_s", "latency_ms", "suite_wall_s", "created_utc", "environment"}
    | {"signature"}
)


def without_timings(value: Any) -> Any:
    """`value` (a record, or records) without the fields of `TIMING_FIELDS`, recursively."""
    if isinstance(value, dict):
        return {k: without_timings(v) for k, v in value.items() if k not in TIMING_FIELDS}
    if isinstance(value, list):
        return [without_timings(v) for v in value]
    return value


def _now_utc() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


@dataclass(frozen=True)
class SuiteResult:
    """One predictor on every task of a suite.

    Attributes:
        entry: the board row (name and factory).
        suite: the suite.
        tasks: task name → outcome, in the suite's order.
        command: the command line that produced it.
        created_utc: ISO time of the result (set here, in the parent).
        seal: the seal of an official run (hidden test sets), or None (public seeds).
    """

    entry: Entry
    suite: Suite
    tasks: dict[str, TaskOutcome]
    command: str = ""
    created_utc: str = field(default_factory=_now_utc)
    seal: Seal | None = None

    @property
    def status(self) -> str:
        """``ok`` (every task scored), ``partial`` or ``failed`` (none scored)."""
        n_ok = sum(t.status == "ok" for t in self.tasks.values())
        return "ok" if n_ok == len(self.tasks) else ("failed" if not n_ok else "partial")

    def __repr__(self) -> str:
        """A line for the row and the suite, then one per task with its status and score."""
        lines = [
            f"SuiteResult({self.entry.name!r} on {self.suite.name} {self.suite.version}: "
            f"{self.status}, {len(self.tasks)} tasks, {'sealed' if self.seal else 'public'} "
            f"seeds, {self.created_utc}"
        ]
        for name, t in self.tasks.items():
            if isinstance(t, TaskResult):
                online = "" if t.online is None else f", commit score {ci_text(t.online.score)}"
                lines.append(f"  {name}: ok, primary {ci_text(t.primary, ' %')}{online}")
            elif isinstance(t, FailedTask):
                lines.append(f"  {name}: failed ({t.failure.cause}, seed {t.seed})")
            else:
                lines.append(f"  {name}: {t.status}")
        return "\n".join(lines) + ")"

    def to_record(self) -> dict[str, Any]:
        """The stored record (`leaderboard.protocol.store`): JSON types, floats rounded to
        `RECORD_DIGITS`. The overall score is computed from the rounded per-reach values, so
        it can be recomputed from the record alone."""
        from baselines.determinism import kernel_pins
        from baselines.io import package_versions
        from human_models.provenance import environment

        tasks = to_jsonable({n: t.as_dict() for n, t in self.tasks.items()}, digits=RECORD_DIGITS)
        ok = [b for b in tasks.values() if b["status"] == "ok"]
        overall: dict[str, Any] = {"n_tasks": len(ok), "complete": len(ok) == len(tasks)}
        if ok:
            overall.update(overall_score(ok))
        record = {
            "schema": RESULT_SCHEMA,
            "schema_version": RESULT_SCHEMA_VERSION,
            "name": self.entry.name,
            "predictor": self.entry.to_dict(),
            "suite": {
                "name": self.suite.name,
                "version": self.suite.version,
                "hash": self.suite.content_hash(),
            },
            "status": self.status,
            "failures": [
                {"task": name, **b["failure"], "seed": b.get("seed")}
                for name, b in tasks.items()
                if b["status"] == "failed"
            ],
            "created_utc": self.created_utc,
            "command": self.command,
            "sealed": self.seal is not None,
            "secret_sha256": None if self.seal is None else self.seal.fingerprint,
            "isolation": isolation_held(tasks.values()),
            "pretraining": pretraining_of(tasks.values()) if self.entry.trusted else None,
            "environment": environment(package_versions(), kernel_pins()),
            "primary_score": COMMIT_DOC,
            "early_accuracy": PRIMARY_DOC,
            "task_order": list(tasks),
            "tasks": tasks,
            "overall": overall,
        }
        out: dict[str, Any] = to_jsonable(record, digits=RECORD_DIGITS)
        return out


def isolation_held(blocks: Iterable[Mapping[str, Any]]) -> dict[str, bool]:
    """Per part of the sandbox's jail (``predictor_info.isolation`` of each task block), whether
    it held on every task that reported it."""
    held: dict[str, bool] = {}
    for b in blocks:
        for k, v in ((b.get("predictor_info") or {}).get("isolation") or {}).items():
            held[k] = held.get(k, True) and bool(v)
    return dict(sorted(held.items()))


def pretraining_of(blocks: Iterable[Mapping[str, Any]]) -> dict[str, Any] | None:
    """What a built-in row's shipped weights were pre-trained on: the first
    ``predictor_info.pretraining`` of its task blocks (written by the parent,
    `leaderboard.execution.entries.Entry.pretraining`), None when no block has one."""
    for b in blocks:
        info = (b.get("predictor_info") or {}).get("pretraining")
        if isinstance(info, Mapping):
            return dict(info)
    return None


def overall_score(blocks: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The overall scores of the task blocks of a record: the commit score (mean over the
    tasks with an online part, `leaderboard.protocol.commit_score.overall_commit_score`) and the
    early accuracy (mean primary score, a 95 % CI from independent per-task bootstraps of the
    per-reach primary scores of the primary protocol's reaches; task i uses bootstrap seed i).
    ``score`` is the commit score when every task has one, else the early accuracy
    (``score_name`` says which). A trained policy's blocks have no offline part: its early
    accuracy is None."""
    out: dict[str, Any] = {"early_accuracy": None}
    offline = [b for b in blocks if "per_reach" in b]  # a policy's blocks are online only
    reps = []
    for i, b in enumerate(offline):
        pr = b["per_reach"]
        values = np.array(pr["primary"], dtype=np.float64)
        keep = primary_mask(pr)
        reps.append(bootstrap_replicates(values[keep], np.array(pr["seed"])[keep], seed=i))
    if offline:
        early = float(np.mean([b["primary"]["mean"] for b in offline]))
        lo, hi = np.quantile(np.mean(reps, axis=0), [0.025, 0.975])
        ci = [float(lo), float(hi)]
        out["early_accuracy"] = {"score": round(early, RECORD_DIGITS), "ci": ci}
    commit = overall_commit_score(blocks)
    out["commit_score"] = commit
    if commit is not None and (commit["n_tasks"] == len(blocks) or not offline):
        out.update(
            score=round(commit["score"], RECORD_DIGITS), ci=commit["ci"], score_name="commit_score"
        )
    else:
        out.update(
            score=out["early_accuracy"]["score"],
            ci=out["early_accuracy"]["ci"],
            score_name=PRIMARY_SCORE,
        )
    return out


def primary_mask(per_reach: Mapping[str, Any]) -> np.ndarray:
    """The reaches of the primary protocol in a ``per_reach`` block: the unseen people's when
    the test has any, else all."""
    seen = np.array(per_reach.get("person_seen") or [False] * len(per_reach["primary"]), bool)
    return ~seen if (~seen).any() else np.ones(seen.size, dtype=bool)
