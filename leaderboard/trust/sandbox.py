"""Run a submitted predictor in a jailed child process with a wall-clock and a memory limit.

The parent (the leaderboard) holds the datasets and the labels; the child runs in a jail
(`leaderboard.trust.jail`: own session and PID namespace, no network, read-only file system but its
private temporary directory, an unprivileged uid, memory and process caps on its whole tree, capped
output) and its replies are bytes (`leaderboard.trust.wire`), never pickles. It only imports the
submission, builds the predictor from its factory, fits it on the training split it is sent, and
answers ``reset``/``update`` calls with beliefs, which the parent checks against the contract
(`Belief.validate`) and times with its own clock.

A `SandboxedPredictor` is the parent's stand-in for the predictor: it has the `Predictor` methods
the evaluation calls (``reset``, ``update``; ``set_label`` only for a built-in upper bound, the
``oracle`` row), so `leaderboard.protocol.offline.evaluate_offline` and the commit policies of
`baselines.wrappers` run unchanged on it. Anything that goes wrong (import, factory, ``fit`` or
``update`` errors, a broken belief, the time budget, memory, an exit, the child's death) raises
`leaderboard.trust.failures.SubmissionFailure` naming the cause and the fix, and the child's whole
process tree is killed. The child's side is `leaderboard.trust.child`.

Factory specs: ``package.module:factory`` (importable module) or ``path/to/file.py:factory``; the
factory is called with no arguments and returns an unfitted predictor. Built-in predictors are
``builtin:NAME`` with options (`FactorySpec.builtin`).
"""

from __future__ import annotations

import os
import time
from collections.abc import Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from typing import Any

import numpy as np

from baselines.base import Belief, Frame, frames_of
from human_models import Layout, ReachDataset, ReachTrajectory
from human_models.fileio import BoundedReadError, check_folder
from leaderboard.trust import wire
from leaderboard.trust.failures import FAILURE_CAUSES, SubmissionFailure
from leaderboard.trust.jail import Jail
from leaderboard.trust.public import public_view
from leaderboard.trust.spec import DEFAULT_MEMORY_MB, DEFAULT_WALL_S, FactorySpec, Limits

__all__ = [
    "DEFAULT_MEMORY_MB",
    "DEFAULT_WALL_S",
    "FactorySpec",
    "Limits",
    "SandboxedPredictor",
    "Stream",
    "validate_factory",
]


def _child_spec(spec: FactorySpec) -> dict[str, Any]:
    """`spec` as sent to the child: a relative ``path/to/file.py`` made absolute (the child's
    working directory is its private temporary directory)."""
    d = spec.to_dict()
    mod, _, attr = spec.target.rpartition(":")
    if not spec.is_builtin and (mod.endswith(".py") or "/" in mod or os.sep in mod):
        d["target"] = f"{os.path.abspath(mod)}:{attr}"
    return d


# -- the parent ------------------------------------------------------------------------------------


#: most bytes and entries of a file submission's folder (its snapshot in the child and its
#: part of the cell key; the child's tmpfs for it is `leaderboard.trust.jail.COPY_MB`)
MAX_FOLDER_BYTES, MAX_FOLDER_FILES = 200 << 20, 10_000


def _exposed(mod: str) -> tuple[str, ...]:
    """What the child must read of a submission besides ``sys.path``: a file submission's own
    folder (read-only; nothing else of the host's folders), checked against
    `MAX_FOLDER_BYTES` and `MAX_FOLDER_FILES` (`SubmissionFailure` otherwise)."""
    if not os.path.isabs(mod):
        return ()
    folder = os.path.dirname(mod)
    fix = "put the submission and the files it needs in a folder of their own"
    try:
        check_folder(folder, MAX_FOLDER_BYTES, MAX_FOLDER_FILES, fix)
    except (BoundedReadError, OSError) as exc:
        raise SubmissionFailure("import", f"{mod}: {exc}") from None
    return (folder,)


@dataclass(frozen=True)
class Stream:
    """What streaming a dataset's reaches returned, per reach in the dataset's order.

    Attributes:
        beliefs: (T, K) probabilities, one row per frame.
        forecasts: per frame the belief's forecast (None when it made none).
        latency_ms: (T,) update latencies in milliseconds, timed by the parent.
    """

    beliefs: list[np.ndarray]
    forecasts: list[list[np.ndarray | None]]
    latency_ms: list[np.ndarray]

    @property
    def all_latency_ms(self) -> np.ndarray:
        """Every update's latency (ms), reach after reach."""
        return np.concatenate(self.latency_ms) if self.latency_ms else np.zeros(0)


class _Config:
    """A read-only stand-in for the child's config (what `evaluate_offline` records)."""

    def __init__(self, d: dict[str, Any] | None) -> None:
        self._d = d

    def to_dict(self) -> dict[str, Any] | None:
        return None if self._d is None else dict(self._d)


class SandboxedPredictor:
    """The parent's handle on a predictor running in a jailed child process.

    Use as a context manager (the child's whole process tree is killed on exit). Methods mirror the
    `Predictor` contract; each call waits at most for what is left of ``limits.wall_s``. Every reply
    is read as bytes (`leaderboard.trust.wire`, capped in size, shapes checked) and timed by the
    parent: the child's own clock is never trusted.

    Attributes:
        info: ``name``, ``class``, ``config`` and ``uses_label`` reported by the child.
        isolation: which isolation held for this child (`leaderboard.trust.jail.ISOLATION_KEYS`).
        last_ms: latency of the last `update` (milliseconds), timed by the parent: the round
            trip minus the pipe overhead calibrated before the submission was imported.
        fit_s: seconds of the last `fit`, timed by the parent the same way.

    `stream` returns what a pass over a dataset's reaches produced (`Stream`); the handle keeps
    no record of past reaches.
    """

    def __init__(
        self, spec: FactorySpec, limits: Limits | None = None, *, allow_label: bool = False
    ) -> None:
        self.spec = spec
        self.limits = limits or Limits()
        self._allow_label = allow_label and spec.is_builtin
        self._jail: Jail | None = None
        self._conn: Connection | None = None
        self._deadline = 0.0
        self.info: dict[str, Any] = {}
        self.isolation: dict[str, bool] = {}
        self.overhead_ms = 0.0
        self.last_ms = float("nan")
        self.layout: Layout | None = None
        self.fit_s = float("nan")

    # -- lifecycle ----------------------------------------------------------------------------
    def start(self) -> SandboxedPredictor:
        """Start the jailed child, calibrate the pipe overhead, then have the child import and
        build the predictor; returns self."""
        self._deadline = time.monotonic() + self.limits.wall_s
        self._jail = Jail(self.limits.memory_mb)
        spec = _child_spec(self.spec)
        mod = spec["target"].rpartition(":")[0]
        self._conn = Connection(self._jail.start(_exposed(mod)).detach())
        self._jail.arm(self._deadline)
        hello = self._recv("start").value
        facts = hello.get("isolation") if isinstance(hello, dict) else None
        self.isolation = self._jail.isolation(facts if isinstance(facts, dict) else {})
        self._calibrate()
        self.info = wire.describe_fields(self._call("build", spec, phase="import").value)
        return self

    def _calibrate(self, n: int = 24) -> None:
        """The round-trip overhead of an update-shaped call (median of `n` after a warm-up),
        answered by the child's own code before any submission code is imported."""
        hand, joints = np.zeros(3), np.zeros((13, 3))
        times = []
        for _ in range(n + 4):
            t0 = time.perf_counter()
            self._call("echo", 8, 0.0, hand, joints, None, cap=wire.message_cap(1, 8))
            times.append(time.perf_counter() - t0)
        self.overhead_ms = float(np.median(times[4:])) * 1e3

    @property
    def pid(self) -> int | None:
        """The child's process id (None before `start` and after `close`)."""
        proc = None if self._jail is None else self._jail.proc
        return None if proc is None else proc.pid

    @property
    def jail(self) -> Jail | None:
        """The child's `leaderboard.trust.jail.Jail` (None before `start` and after `close`)."""
        return self._jail

    @property
    def alive(self) -> bool:
        """The child is running and its pipe open."""
        proc = None if self._jail is None else self._jail.proc
        return proc is not None and proc.poll() is None and self._conn is not None

    def rebuild(self, spec: FactorySpec, limits: Limits) -> SandboxedPredictor:
        """Reuse this (warm) child for a new built-in predictor: a fresh instance, a fresh
        wall-clock budget, cleared records. The memory limit stays the one the child started
        with. Built-ins only (submissions always get a fresh process)."""
        if not (spec.is_builtin and self.spec.is_builtin):
            raise PermissionError("only built-in predictors share a warm sandbox")
        self.spec, self.limits = spec, limits
        self._deadline = time.monotonic() + limits.wall_s
        if self._jail is not None:
            self._jail.arm(self._deadline)
        self.layout, self.fit_s, self.last_ms = None, float("nan"), float("nan")
        self.info = wire.describe_fields(self._call("build", _child_spec(spec)).value)
        return self

    def close(self) -> None:
        """Stop the child (politely, then by force): no process of its tree survives."""
        if self._conn is not None:
            try:
                self._conn.send(("close",))
            except (OSError, ValueError):
                pass
        if self._jail is not None:
            self._jail.wait(1.0)
            self._jail.kill()
        if self._conn is not None:
            self._conn.close()
        self._conn = None
        self._jail = None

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
        if self._jail is not None:
            self._jail.kill()
        return SubmissionFailure(cause, detail)

    def _timeout(self, phase: str) -> SubmissionFailure:
        return self._fail(
            "timeout",
            f"{self.spec.target} exceeded the wall-clock limit of {self.limits.wall_s:g} s "
            f"during {phase}() (its whole process tree was killed)",
        )

    def _died(self, phase: str) -> SubmissionFailure:
        """The failure of a child that closed its pipe: memory, a signal or an exit."""
        assert self._jail is not None
        return self._fail(*self._jail.exit_cause(phase, self.spec.target))

    def _recv(self, phase: str, cap: int | None = None, n_beliefs: int = 0) -> wire.Message:
        """The next reply (at most `cap` bytes, `n_beliefs` beliefs) as a decoded
        `wire.Message`; an error reply, a timeout, a dead child or a malformed message is a
        `SubmissionFailure`."""
        assert self._conn is not None and self._jail is not None, "sandbox not started"
        cap = wire.message_cap() if cap is None else cap
        try:
            raw = wire.read_frame(self._conn.fileno(), cap, self._deadline)
        except TimeoutError:
            raise self._timeout(phase) from None
        except (EOFError, OSError):
            if self._jail.watchdog_fired:
                raise self._timeout(phase) from None
            raise self._died(phase) from None
        except wire.FrameTooLarge:
            cause = "invalid_belief" if phase in ("update", "reset") else "protocol"
            raise self._fail(
                cause,
                f"{self.spec.target}: a reply of more than {cap} bytes during {phase}() (beliefs "
                f"are capped: forecasts at most {wire.MAX_FORECAST_STEPS} frames)",
            ) from None
        try:
            msg = wire.decode(raw, n_beliefs)
        except wire.WireError as exc:
            raise self._fail("protocol", f"{self.spec.target} during {phase}(): {exc}") from None
        if msg.status == "ok":
            return msg
        err = msg.value if isinstance(msg.value, dict) else {}
        cause, detail = str(err.get("cause", "crash")), str(err.get("detail", ""))
        if cause not in FAILURE_CAUSES:
            cause = "crash"
        if self._jail.oom_killed():  # a process of the tree was killed for memory
            cause, detail = "memory", f"{detail} (after an out-of-memory kill in its tree)"
        if cause == "memory":
            detail = f"{detail} (limit {self.limits.memory_mb} MiB)"
        raise self._fail(cause, f"{self.spec.target}: {detail}".rstrip())

    def _call(
        self, op: str, *args: Any, phase: str | None = None, cap: int | None = None, n: int = 0
    ) -> wire.Message:
        self._send(op, args)
        return self._recv(phase or op, cap, n)

    def _send(self, op: str, args: tuple[Any, ...]) -> float:
        """Send one call; returns the parent's clock once it is written."""
        if self._conn is None:
            raise SubmissionFailure("crash", f"the sandbox of {self.spec.target} is not running")
        if self._conn.poll(0):  # a reply sent ahead (pipelined answers would fake the latency)
            self._recv(op)  # a death or an error reply is reported as such
            raise self._fail(
                "protocol", f"{self.spec.target}: the child sent a reply before {op}() was called"
            )
        try:
            self._conn.send((op, *args))
        except (OSError, ValueError) as exc:
            if self._jail is not None and self._jail.watchdog_fired:
                raise self._timeout(op) from None
            raise self._fail("crash", f"cannot reach the child during {op}() ({exc})") from exc
        return time.perf_counter()

    def _timed(
        self, op: str, *args: Any, cap: int | None = None, n: int = 0, from_sent: bool = False
    ) -> tuple[wire.Message, float]:
        """`_call` and its duration (s) by the parent's clock: minus the calibrated overhead,
        or (`from_sent`, for a large message such as a dataset) from the moment it is sent."""
        t0 = time.perf_counter()
        sent = self._send(op, args)
        msg = self._recv(op, cap, n)
        if from_sent:
            return msg, time.perf_counter() - sent
        return msg, max(0.0, time.perf_counter() - t0 - self.overhead_ms * 1e-3)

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
        """Fit the child's predictor on `dataset` (its `leaderboard.trust.public.public_view` is
        what crosses the pipe: no seed, no profile, opaque person ids); ``fit_s`` is the parent's
        measure of it, from the moment the dataset is sent to the reply (a value outside
        [0, wall-clock limit] is a contract error)."""
        _, fit_s = self._timed("fit", public_view(dataset), from_sent=True)
        if not 0.0 <= fit_s <= self.limits.wall_s + 1.0:
            raise self._fail("fit", f"{self.spec.target}: fit took an impossible {fit_s!r} s")
        self.fit_s = fit_s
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

    def _flush_reset(self) -> None:
        layout, start, prior = self._pending_reset
        self._call("reset", layout, start, prior, self._label)

    def _parts(self, arrays: dict[str, np.ndarray], k: int, prefix: str = "") -> tuple:
        try:
            return wire.belief_parts(arrays, k, prefix)
        except wire.WireError as exc:
            raise self._fail("invalid_belief", f"{self.spec.target}: {exc}") from None

    def _belief(self, parts: tuple, t: float) -> Belief:
        """The `Belief` of a reply's parts, checked against the contract (a broken one is an
        ``invalid_belief`` failure)."""
        assert self.layout is not None
        probs, mean, prec, fc = parts
        belief = Belief(probs, mean=mean, precision=prec, forecast=fc)
        try:
            belief.validate(self.layout.n_targets)
        except ValueError as exc:
            raise self._fail(
                "invalid_belief", f"{self.spec.target}: frame t={t:.3f} s: {exc}"
            ) from None
        return belief

    def update(self, frame: Frame) -> Belief:
        """The child's belief after `frame`, checked against the contract; its latency (ms,
        timed by the parent) is ``last_ms``."""
        if self.layout is None:
            raise RuntimeError("call reset(layout) before update()")
        joints, arm = frame.joints, frame.arm_angles
        msg, secs = self._timed(
            "update",
            float(frame.t),
            np.asarray(frame.hand, dtype=np.float64),
            None if joints is None else np.asarray(joints, dtype=np.float64),
            None if arm is None else np.asarray(arm, dtype=np.float64),
            cap=wire.message_cap(1, self.layout.n_targets),
        )
        belief = self._belief(self._parts(msg.arrays, self.layout.n_targets), float(frame.t))
        self.last_ms = secs * 1e3
        return belief

    def stream(self, reaches: ReachDataset, priors: Sequence[Any] | None = None) -> Stream:
        """Stream every reach of `reaches` (reset with its start, ``priors[i]`` and, for a
        built-in upper bound, its label; then every frame) and return what came back.

        A built-in (trusted code) gets one message per reach and the child calls ``update`` on
        its frames one by one; a submission is called frame by frame, so it never holds a frame
        before it answered the one before."""
        out = Stream([], [], [])
        for i, tr in enumerate(reaches):
            start = tr.start if tr.start >= 0 else None
            prior = None if priors is None else priors[i]
            if self.spec.is_builtin:
                beliefs, ms = self._stream_reach(reaches.layout, start, prior, tr)
            else:
                self.reset(reaches.layout, start=start, prior=prior)
                beliefs, ms = [], []
                for fr in frames_of(tr):
                    beliefs.append(self.update(fr))
                    ms.append(self.last_ms)
            out.beliefs.append(np.array([b.probs for b in beliefs]))
            out.forecasts.append([b.forecast for b in beliefs])
            out.latency_ms.append(np.asarray(ms, dtype=np.float64))
        return out

    def _stream_reach(
        self, layout: Layout, start: int | None, prior: Any, tr: ReachTrajectory
    ) -> tuple[list[Belief], list[float]]:
        """One reach in one message (built-ins only): its beliefs and per-frame latencies."""
        self.layout = layout
        label = int(tr.target) if self.uses_label else None
        frames = frames_of(tr)
        payload = [(float(f.t), f.hand, f.joints, f.arm_angles) for f in frames]
        k = layout.n_targets
        cap = wire.message_cap(len(frames), k)
        msg, total_s = self._timed(
            "stream", layout, start, prior, label, payload, cap=cap, n=len(frames)
        )
        beliefs = [
            self._belief(self._parts(msg.arrays, k, f"{j}."), float(f.t))
            for j, f in enumerate(frames)
        ]
        return beliefs, wire.stream_latencies_ms(msg.value, len(frames), total_s)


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
        streamed = sb.stream(ReachDataset(picks, lay))
        n = sum(len(b) for b in streamed.beliefs)
        # a task-level prior must be accepted too (PFT Eq. 5)
        sb.reset(lay, prior=np.full(lay.n_targets, 1.0 / lay.n_targets))
        sb.update(frames_of(picks[0])[0])
        lat = np.append(streamed.all_latency_ms, sb.last_ms)
        return {
            "factory": spec.target,
            "predictor": sb.info,
            "layout": lay.name,
            "fit_s": round(sb.fit_s, 4),
            "updates_checked": n + 1,
            "update_ms_median": round(float(np.median(lat)), 4),
            "isolation": dict(sb.isolation),
        }
