"""The rows of the board: a display name and how to build the predictor (`Entry`).

A row's key is its display name *and* its factory target: the names of the built-ins
(`reserved_names`: ``oracle``, ``random`` and every registered baseline) belong to the built-ins,
and a submission cannot take a name another target already holds (`check_submission_name`).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from human_models.fileio import to_jsonable
from leaderboard.protocol.suites import Task
from leaderboard.trust.sandbox import FactorySpec
from leaderboard.trust.spec import make_builtin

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
    "inverse_planning",
    "popnet",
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
        kind: ``builtin`` (trusted code: shares a warm sandbox), ``submission`` or ``policy``
            (a trained RL run, target ``<run folder>:policy``;
            `leaderboard.execution.policy_entry`).
    """

    name: str
    spec: FactorySpec
    kind: str = "submission"

    @property
    def trusted(self) -> bool:
        """A built-in: trusted code (it shares a warm sandbox and streams a reach per message)."""
        return self.kind == "builtin"

    @property
    def is_policy(self) -> bool:
        """A trained RL run (scored on its paired test episodes only)."""
        return self.kind == "policy"

    def cell_seeds(self, task: Task) -> list[int | None]:
        """The cells of `task` for this entry: one per task seed, one (None) for a policy."""
        return [None] if self.is_policy else list(task.seeds)

    @property
    def reference(self) -> str | None:
        """What a reference row stands for (``upper bound``, ``chance``), else None."""
        b = self.spec.builtin_name
        return REFERENCE_ROWS.get(b) if b else None

    def spec_for(self, task: Task) -> FactorySpec:
        """The factory for `task`: built-ins get the task's config choice and options."""
        b = self.spec.builtin_name if not self.is_policy else None
        if b is None:
            return self.spec
        return FactorySpec(
            self.spec.target,
            {**self.spec.options, **task.options_for(b)},
            tiny=task.config == "tiny",
        )

    def pretraining(self, task: Task) -> dict[str, Any] | None:
        """What a built-in's shipped weights were pre-trained on for `task`
        (`baselines.base.Predictor.pretraining`, as a dict), asked of the predictor built here,
        in the trusted parent, as the sandbox child builds it; never of the child. None for a
        submission or a policy (their own claims are not taken) and for a built-in without
        shipped weights."""
        if not self.trusted:
            return None
        spec = self.spec_for(task)
        return builtin_pretraining(json.dumps(to_jsonable(spec.to_dict()), sort_keys=True))

    def to_dict(self) -> dict[str, Any]:
        """The ``predictor`` field of a record."""
        return {
            "name": self.name,
            "kind": self.kind,
            "reference": self.reference,
            **self.spec.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Entry:
        """Inverse of `to_dict`."""
        spec = FactorySpec(d["target"], d.get("options", {}), tiny=d.get("tiny", False))
        return cls(d["name"], spec, d["kind"])


@functools.cache
def builtin_pretraining(spec_json: str) -> dict[str, Any] | None:
    """`Predictor.pretraining` of the built-in of a `FactorySpec` (its ``to_dict`` as JSON), built
    as the sandbox child builds it (`leaderboard.trust.spec.make_builtin`); None when it has
    none or cannot be built (the child then reports the failure)."""
    try:
        info = make_builtin(json.loads(spec_json)).pretraining()
    except Exception:
        return None
    return None if info is None else info.to_dict()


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


def name_key(name: str) -> str:
    """`name` as compared for collisions: its confusables skeleton (`leaderboard.trust.names`:
    ``PFT``, ``p-f-t``, ``рft`` with a Cyrillic р and ``pft`` are one name)."""
    from leaderboard.trust.names import skeleton

    return skeleton(name)


def reserved_names() -> frozenset[str]:
    """The `name_key` of every built-in row: the reference rows, `BUILTIN_PREDICTORS` and every
    registered predictor."""
    from baselines.registry import available

    names = {*REFERENCE_ROWS, *BUILTIN_PREDICTORS, *available()}
    return frozenset(name_key(n) for n in names)


def check_submission_name(name: str, target: str, records: Iterable[Mapping[str, Any]] = ()) -> str:
    """`name` NFKC-normalised (`leaderboard.trust.names.clean_name`); refused when it holds control,
    format or bidi characters, is a built-in's (compared on the confusables skeleton), or
    stored `records` hold it for another factory target (a row's key is name plus target).

    Raises:
        ValueError: naming the problem and the fix.
    """
    from leaderboard.trust.names import clean_name

    name = clean_name(name)
    key = name_key(name)
    if not key:
        raise ValueError(f"submission name {name!r} needs at least one letter or digit")
    if key in reserved_names() or target.startswith("builtin:"):
        raise ValueError(
            f"the name {name!r} is reserved for the built-in predictor of that name; submit "
            "under a name of your own (e.g. 'my-pft')"
        )
    for rec in records:
        other = str((rec.get("predictor") or {}).get("target", ""))
        if name_key(str(rec.get("name", ""))) == name_key(name) and other != target:
            raise ValueError(
                f"the name {name!r} is already on the board for the factory {other!r} "
                f"(stored in {rec.get('_file', 'the store')}); a name keeps its factory: submit "
                f"{target!r} under another name"
            )
    return name
