"""Run a submitted predictor in a child process with a wall-clock and a memory limit.

The parent (the leaderboard) holds the datasets and the labels; the child only imports the
submission, builds the predictor from its factory, fits it on the training split it is sent, and
answers ``reset``/``update`` calls with beliefs. The parent checks every belief against the
contract (`Belief.validate`), so a broken submission cannot report a valid-looking score.

A `SandboxedPredictor` is a stand-in for the real predictor in the parent: it has the
`Predictor` methods the evaluation calls (``reset``, ``update``; ``set_label`` only for a
built-in upper bound, the ``oracle`` reference row), so `leaderboard.offline.evaluate_offline`
and the commit policies of `baselines.wrappers` run unchanged on it while the predictor itself
lives in the child.

Anything that goes wrong — the module does not import, the factory or ``fit``/``update`` raises,
probabilities are NaN, unnormalized or of the wrong length, the time budget runs out, memory runs
out, the child dies — raises `leaderboard.failures.SubmissionFailure` with a ``cause`` and a
message that names the cause and the fix. The child is then killed; nothing else is affected.
The child's side is `leaderboard.child`.

Factory specs: ``package.module:factory`` (importable module) or ``path/to/file.py:factory``; the
factory is called with no arguments and returns an unfitted predictor. Built-in predictors are
``builtin:NAME`` with options (`FactorySpec.builtin`).
"""

from __future__ import annotations

import multiprocessing as mp
import time
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from baselines.base import Belief, Frame, frames_of
from human_models import Layout, ReachDataset
from leaderboard.child import child_main
from leaderboard.failures import FAILURE_CAUSES, SubmissionFailure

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


@dataclass(frozen=True)
class Limits:
    """Limits of one sandboxed run.

    Attributes:
        wall_s: wall-clock seconds from the child's start to the last call.
        memory_mb: address-space limit of the child (RLIMIT_AS), MiB; 0 = none.
    """

    wall_s: float = DEFAULT_WALL_S
    memory_mb: int = DEFAULT_MEMORY_MB

    def __post_init__(self) -> None:
        if not self.wall_s > 0:
            raise ValueError(f"wall_s must be > 0 seconds, got {self.wall_s}")
        if self.memory_mb < 0:
            raise ValueError(f"memory_mb must be >= 0 MiB (0 = no limit), got {self.memory_mb}")


# -- the parent ------------------------------------------------------------------------------------


class _Config:
    """A read-only stand-in for the child's config (what `evaluate_offline` records)."""

    def __init__(self, d: dict[str, Any] | None) -> None:
        self._d = d

    def to_dict(self) -> dict[str, Any] | None:
        return None if self._d is None else dict(self._d)


class SandboxedPredictor:
    """The parent's handle on a predictor running in a child process.

    Use as a context manager (the child is always terminated on exit). Methods mirror the
    `Predictor` contract; each call waits at most for what is left of ``limits.wall_s``.

    Attributes:
        info: ``name``, ``class``, ``config`` and ``uses_label`` reported by the child.
        update_ms: latencies of every `update` measured in the child (milliseconds), the
            honest per-update cost without the inter-process round trip.
        traces: one (T, K) array of returned probabilities per `reset` (what the runner
            turns into accuracy–decision-time fronts).
        forecasts: per reset, the list of `Belief.forecast` arrays (None when absent).
    """

    def __init__(
        self, spec: FactorySpec, limits: Limits | None = None, *, allow_label: bool = False
    ) -> None:
        self.spec = spec
        self.limits = limits or Limits()
        self._allow_label = allow_label and spec.is_builtin
        self._proc: Any = None
        self._conn: Connection | None = None
        self._deadline = 0.0
        self.info: dict[str, Any] = {}
        self.update_ms: list[float] = []
        self.traces: list[list[np.ndarray]] = []
        self.forecasts: list[list[np.ndarray | None]] = []
        self.layout: Layout | None = None
        self.fit_s = float("nan")
        self._prefetch: list[list[Frame]] | None = None
        self._cache: list[Any] = []
        self._reach = -1

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> SandboxedPredictor:
        """Spawn the child, which imports and builds the predictor; returns self."""
        ctx = mp.get_context("spawn")
        parent, child = ctx.Pipe(duplex=True)
        self._deadline = time.monotonic() + self.limits.wall_s
        self._proc = ctx.Process(
            target=child_main,
            args=(child, self.spec.to_dict(), self.limits.memory_mb),
            daemon=True,
            name=f"sandbox:{self.spec.target}",
        )
        self._proc.start()
        child.close()
        self._conn = parent
        self.info = self._recv("import")
        return self

    @property
    def pid(self) -> int | None:
        """The child's process id (None before `start` and after `close`)."""
        return None if self._proc is None else self._proc.pid

    @property
    def alive(self) -> bool:
        """The child is running and its pipe open."""
        return self._proc is not None and self._proc.is_alive() and self._conn is not None

    def rebuild(self, spec: FactorySpec, limits: Limits) -> SandboxedPredictor:
        """Reuse this (warm) child for a new built-in predictor: a fresh instance, a fresh
        wall-clock budget, cleared records. The memory limit stays the one the child started
        with. Built-ins only (submissions always get a fresh process)."""
        if not (spec.is_builtin and self.spec.is_builtin):
            raise PermissionError("only built-in predictors share a warm sandbox")
        self.spec, self.limits = spec, limits
        self._deadline = time.monotonic() + limits.wall_s
        self.update_ms, self.traces, self.forecasts = [], [], []
        self._prefetch, self.layout, self.fit_s = None, None, float("nan")
        self.info = self._call("build", spec.to_dict())
        return self

    def close(self) -> None:
        """Stop the child (politely, then by force)."""
        if self._conn is not None:
            try:
                self._conn.send(("close",))
            except (OSError, ValueError):
                pass
        if self._proc is not None:
            self._proc.join(timeout=2.0)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(timeout=2.0)
        if self._conn is not None:
            self._conn.close()
        self._conn = None
        self._proc = None

    def __enter__(self) -> SandboxedPredictor:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def time_left_s(self) -> float:
        """Seconds left of the wall-clock limit."""
        return self._deadline - time.monotonic()

    # -- calls --------------------------------------------------------------------------------
    def _fail(self, cause: str, detail: str) -> SubmissionFailure:
        if self._proc is not None and self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=2.0)
        return SubmissionFailure(cause, detail)

    def _recv(self, phase: str) -> Any:
        assert self._conn is not None, "sandbox not started"
        left = self.time_left_s
        if left <= 0 or not self._conn.poll(left):
            raise self._fail(
                "timeout",
                f"{self.spec.target} exceeded the wall-clock limit of {self.limits.wall_s:g} s "
                f"during {phase}()",
            )
        try:
            msg = self._conn.recv()
        except (EOFError, OSError):
            self._proc.join(timeout=2.0)
            code = self._proc.exitcode
            if code is not None and code < 0 and -code == 9 and self.limits.memory_mb:
                raise self._fail(
                    "memory",
                    f"the child was killed (signal 9) during {phase}(), most likely for memory "
                    f"beyond the {self.limits.memory_mb} MiB limit",
                ) from None
            raise self._fail(
                "crash", f"the child process died during {phase}() (exit code {code})"
            ) from None
        if msg[0] == "ok":
            return msg[1]
        _, cause, detail = msg
        if cause not in FAILURE_CAUSES:
            cause = "crash"
        if cause == "memory":
            detail = f"{detail} (limit {self.limits.memory_mb} MiB)"
        raise self._fail(cause, f"{self.spec.target}: {detail}".rstrip())

    def _call(self, phase: str, *msg: Any) -> Any:
        if self._conn is None:
            raise SubmissionFailure("crash", f"the sandbox of {self.spec.target} is not running")
        try:
            self._conn.send((phase, *msg))
        except (OSError, ValueError) as exc:
            raise self._fail("crash", f"cannot reach the child during {phase}() ({exc})") from exc
        return self._recv(phase)

    # -- the Predictor contract -----------------------------------------------------------------
    @property
    def name(self) -> str:
        return str(self.info.get("name", self.spec.target))

    @property
    def config(self) -> _Config:
        return _Config(self.info.get("config"))

    @property
    def uses_label(self) -> bool:
        """True only for a built-in upper bound (its class's ``uses_label``: the oracle
        reference row), when the runner allows it."""
        return self._allow_label and bool(self.info.get("uses_label"))

    def fit(self, dataset: ReachDataset) -> SandboxedPredictor:
        """Fit the child's predictor on `dataset` (sent through the pipe); seconds in ``fit_s``."""
        self.fit_s = float(self._call("fit", dataset))
        return self

    def reset(
        self, layout: Layout, *, start: int | None = None, prior: np.ndarray | None = None
    ) -> None:
        """Start a reach (sent with the label for an upper bound, see `set_label`)."""
        self.layout = layout
        self._label: int | None = None
        self._pending_reset = (layout, start, None if prior is None else np.asarray(prior))
        if not self.uses_label:
            self._flush_reset()

    def set_label(self, target: int) -> None:
        """Hand the label to a built-in upper bound (refused for any other predictor)."""
        if not self.uses_label:
            raise PermissionError("only a built-in upper bound (the oracle) may receive labels")
        self._label = int(target)
        self._flush_reset()

    def prefetch(self, reaches: list[list[Frame]] | None) -> None:
        """Trusted built-ins only: the frames of the reaches that the following resets will
        stream, in order. Each reset then sends one reach's frames in one message and the child
        calls ``update`` on them one by one (no per-frame round trip); `update` serves the
        answers and checks each frame is the expected one. None switches back to per-frame
        calls. Never used for submissions (a predictor could peek at the rest of the reach)."""
        if reaches is not None and not self.spec.is_builtin:
            raise PermissionError("prefetch is for built-in predictors only")
        self._prefetch = reaches
        self._reach = -1

    def _flush_reset(self) -> None:
        layout, start, prior = self._pending_reset
        self.traces.append([])
        self.forecasts.append([])
        if self._prefetch is not None:
            self._reach += 1
            frames = self._prefetch[self._reach]
            payload = [(float(f.t), f.hand, f.joints, f.arm_angles) for f in frames]
            self._cache = list(self._call("stream", layout, start, prior, self._label, payload))
            self._cache_frames = frames
            self._pos = 0
            return
        self._call("reset", layout, start, prior, self._label)

    def update(self, frame: Frame) -> Belief:
        """The child's belief after `frame`, checked against the contract (a broken one is an
        ``invalid_belief`` failure); its latency (ms, measured in the child) is recorded."""
        if self.layout is None:
            raise RuntimeError("call reset(layout) before update()")
        if self._prefetch is not None:
            exp = self._cache_frames[self._pos] if self._pos < len(self._cache_frames) else None
            if (
                exp is None
                or exp.t != frame.t
                or not np.array_equal(exp.hand, frame.hand, equal_nan=True)
            ):
                raise RuntimeError("prefetched frames do not match the streamed ones")
            probs, mean, prec, fc, ms = self._cache[self._pos]
            self._pos += 1
        else:
            probs, mean, prec, fc, ms = self._call(
                "update",
                float(frame.t),
                np.asarray(frame.hand, dtype=np.float64),
                None if frame.joints is None else np.asarray(frame.joints, dtype=np.float64),
                None
                if frame.arm_angles is None
                else np.asarray(frame.arm_angles, dtype=np.float64),
            )
        k = self.layout.n_targets
        probs = np.asarray(probs, dtype=np.float64)
        belief = Belief(probs, mean=mean, precision=prec, forecast=fc)
        try:
            belief.validate(k)
        except ValueError as exc:
            raise self._fail(
                "invalid_belief", f"{self.spec.target}: frame t={frame.t:.3f} s: {exc}"
            ) from None
        self.update_ms.append(float(ms))
        self.traces[-1].append(probs)
        self.forecasts[-1].append(fc)
        return belief


def validate_factory(
    spec: FactorySpec, layout: str = "sort_bins", *, timeout_s: float = 120.0
) -> dict[str, Any]:
    """Fast contract check without scoring: build the predictor in a sandbox, fit it on a few
    synthesized reaches of `layout`, stream two test reaches (one with a dropout frame) and check
    every belief. Returns a report; raises `SubmissionFailure` on the first problem."""
    from human_models.layouts import get_layout
    from human_models.synthesis import synthesize

    lay = get_layout(layout)
    ds = synthesize(lay, n_per_class=3, subjects=2, seed=0)
    train, test = ds.split("random", n_train_per_class=2, seed=0)
    picks = [test[0], test[len(test) - 1]]
    hand = np.array(picks[1].hand)
    hand[len(hand) // 2] = np.nan  # a dropout frame, as sensors produce
    picks[1] = picks[1].replace(hand=hand)
    with SandboxedPredictor(spec, Limits(timeout_s, DEFAULT_MEMORY_MB)) as sb:
        sb.fit(train)
        n = 0
        for tr in picks:
            sb.reset(lay, start=tr.start if tr.start >= 0 else None)
            for fr in frames_of(tr):
                sb.update(fr)
                n += 1
        # a task-level prior must be accepted too (PFT Eq. 5)
        sb.reset(lay, prior=np.full(lay.n_targets, 1.0 / lay.n_targets))
        sb.update(frames_of(picks[0])[0])
        lat = np.asarray(sb.update_ms)
        return {
            "factory": spec.target,
            "predictor": sb.info,
            "layout": lay.name,
            "fit_s": round(sb.fit_s, 4),
            "updates_checked": n + 1,
            "update_ms_median": round(float(np.median(lat)), 4),
        }
