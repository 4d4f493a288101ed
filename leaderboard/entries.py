"""The rows of the board: a display name and how to build the predictor (`Entry`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from leaderboard.sandbox import FactorySpec
from leaderboard.suites import Task

#: built-in predictors that are reference rows, not baselines
REFERENCE_ROWS: dict[str, str] = {"oracle": "upper bound", "random": "chance"}
#: every built-in predictor the quick/standard runs include by default, in board order
BUILTIN_PREDICTORS: tuple[str, ...] = (
    "pft",
    "gmm",
    "hint",
    "medirl",
    "fst_trans",
    "ltd_gcn",
    "zero_velocity",
    "constant_velocity",
    "nearest_direction",
    "random",
    "oracle",
)


@dataclass(frozen=True)
class Entry:
    """One row of the board: a display name and how to build the predictor.

    Attributes:
        name: display name.
        spec: factory; for built-ins ``builtin:NAME`` (task options are added per task).
        kind: ``builtin`` (trusted code: shares a warm sandbox) or ``submission``.
    """

    name: str
    spec: FactorySpec
    kind: str = "submission"

    @property
    def reference(self) -> str | None:
        """What a reference row stands for (``upper bound``, ``chance``), else None."""
        b = self.spec.builtin_name
        return REFERENCE_ROWS.get(b) if b else None

    def spec_for(self, task: Task) -> FactorySpec:
        """The factory for `task`: built-ins get the task's config choice and options."""
        b = self.spec.builtin_name
        if b is None:
            return self.spec
        return FactorySpec(
            self.spec.target,
            {**self.spec.options, **task.options_for(b)},
            tiny=task.config == "tiny",
        )

    def to_dict(self) -> dict[str, Any]:
        """The ``predictor`` field of a record."""
        return {"name": self.name, "kind": self.kind, "reference": self.reference,
                **self.spec.to_dict()}  # fmt: skip

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Entry:
        """Inverse of `to_dict`."""
        spec = FactorySpec(d["target"], d.get("options", {}), tiny=d.get("tiny", False))
        return cls(d["name"], spec, d["kind"])


def builtin_entries(names: Sequence[str] | None = None) -> list[Entry]:
    """Entries of the built-in predictors (default `BUILTIN_PREDICTORS` that are registered).

    Raises:
        ValueError: a name is not a registered predictor.
    """
    from baselines.registry import available

    avail = set(available())
    if names is None:
        names = [n for n in BUILTIN_PREDICTORS if n in avail]
    unknown = [n for n in names if n not in avail]
    if unknown:
        raise ValueError(f"unknown predictor(s) {unknown}; available: {sorted(avail)}")
    return [Entry(n, FactorySpec.builtin(n), "builtin") for n in names]
