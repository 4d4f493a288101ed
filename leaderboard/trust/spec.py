"""What a sandboxed run is given: how to build its predictor (`FactorySpec`) and its limits
(`Limits`). Re-exported by `leaderboard.trust.sandbox`."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

#: default limits of one (submission, task) run
DEFAULT_WALL_S = 600.0
DEFAULT_MEMORY_MB = 3072


@dataclass(frozen=True)
class FactorySpec:
    """How to build a predictor: an import path, or a built-in registry name with options.

    Attributes:
        target: ``module:attr``, ``path/to/file.py:attr`` or ``builtin:NAME``.
        options: keyword options of a built-in predictor (`baselines.make`).
        tiny: built-ins only: start from the predictor class's ``"tiny"`` preset (small CPU
            configuration), then apply ``options``.
    """

    target: str
    options: dict[str, Any] = field(default_factory=dict)
    tiny: bool = False

    def __post_init__(self) -> None:
        mod, sep, attr = self.target.rpartition(":")
        if not sep or not mod or not attr:
            raise ValueError(
                f"factory {self.target!r} must look like 'package.module:factory' or "
                "'path/to/file.py:factory' (a module path, a colon, a callable's name)"
            )
        if (self.options or self.tiny) and not self.is_builtin:
            raise ValueError("options and tiny apply to builtin:NAME factories only")

    @classmethod
    def builtin(cls, name: str, **options: Any) -> FactorySpec:
        """The registered predictor `name` (`baselines.make(name, **options)`)."""
        return cls(f"builtin:{name}", dict(options))

    @property
    def is_builtin(self) -> bool:
        """A ``builtin:NAME`` factory (trusted code)."""
        return self.target.startswith("builtin:")

    @property
    def builtin_name(self) -> str | None:
        """NAME of a ``builtin:NAME`` factory, else None."""
        return self.target.split(":", 1)[1] if self.is_builtin else None

    def to_dict(self) -> dict[str, Any]:
        """``{target, options, tiny}`` (part of a record's ``predictor`` field)."""
        return {"target": self.target, "options": dict(self.options), "tiny": self.tiny}


def make_builtin(spec: dict[str, Any]) -> Any:
    """The registered predictor of a ``builtin:NAME`` spec (`FactorySpec.to_dict`): its
    ``tiny`` preset when the spec asks for it and the class has one, updated with the spec's
    options (how the sandbox child builds it; errors propagate)."""
    from baselines.registry import get, make

    name = str(spec["target"]).split(":", 1)[1]
    preset = "tiny" if spec.get("tiny") and "tiny" in get(name).presets else None
    return make(name, preset=preset, **spec.get("options", {}))


@dataclass(frozen=True)
class Limits:
    """Limits of one sandboxed run.

    Attributes:
        wall_s: wall-clock seconds from the child's start to the last call.
        memory_mb: memory of the child's whole process tree (a memory cgroup, else the
            parent's watch) and the address-space limit (RLIMIT_AS) of each of its processes,
            MiB; 0 = none.
    """

    wall_s: float = DEFAULT_WALL_S
    memory_mb: int = DEFAULT_MEMORY_MB

    def __post_init__(self) -> None:
        if not self.wall_s > 0:
            raise ValueError(f"wall_s must be > 0 seconds, got {self.wall_s}")
        if self.memory_mb < 0:
            raise ValueError(f"memory_mb must be >= 0 MiB (0 = no limit), got {self.memory_mb}")
