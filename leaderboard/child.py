"""The sandbox's child process: build the predictor, then answer the parent's calls.

The parent (`leaderboard.sandbox.SandboxedPredictor`) sends tuples ``(op, *args)``; each op has
one handler on `_Server` (`_HANDLERS`), whose reply is ``("ok", value)`` or ``("error", cause,
detail)`` with a cause of `leaderboard.failures.FAILURE_CAUSES` (an unknown one is reported as
a crash by the parent). ``close`` or a closed pipe ends the child.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
import time
import traceback
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

import numpy as np

from baselines.base import Belief, Frame

Reply = tuple[Any, ...]


def _load_factory(target: str) -> Any:
    mod, _, attr = target.rpartition(":")
    if mod.endswith(".py") or os.sep in mod or "/" in mod:
        path = Path(mod)
        if not path.is_file():
            raise ModuleNotFoundError(f"no such file {str(path)!r}")
        name = f"_submission_{path.stem}"
        spec = importlib.util.spec_from_file_location(name, path)
        if spec is None or spec.loader is None:
            raise ImportError(f"cannot import {str(path)!r}")
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    else:
        module = importlib.import_module(mod)
    try:
        return getattr(module, attr)
    except AttributeError:
        raise ImportError(f"module {mod!r} has no attribute {attr!r}") from None


def _seed_globals() -> None:
    """Fixed global RNG states before every build, so that a predictor drawing from numpy's,
    Python's or torch's global generator gets the same numbers in a fresh or a warm child."""
    import random

    random.seed(0)
    np.random.seed(0)  # noqa: NPY002 - seeds the legacy global state a submission may use
    if "torch" in sys.modules:
        sys.modules["torch"].manual_seed(0)


def _build_builtin(spec: dict[str, Any]) -> tuple[str, Any]:
    """A registered predictor (`baselines.registry`): its ``tiny`` preset when the spec asks
    for it and the class has one, updated with the spec's options."""
    from baselines.registry import get, make

    target = spec["target"]
    name = target.split(":", 1)[1]
    try:
        cls = get(name)
        preset = "tiny" if spec.get("tiny") and "tiny" in cls.presets else None
        return "ok", make(name, preset=preset, **spec["options"])
    except Exception as exc:
        return "factory", f"building built-in {target!r} failed: {exc!r}"


def build(spec: dict[str, Any]) -> tuple[str, Any]:
    """Import the submission (cause ``import``) and call its factory (cause ``factory``):
    ``("ok", predictor)`` or ``(cause, detail)``."""
    target = spec["target"]
    _seed_globals()
    if target.startswith("builtin:"):
        return _build_builtin(spec)
    try:
        factory = _load_factory(target)
    except BaseException as exc:  # ImportError, SyntaxError, errors at import time
        return "import", f"importing {target!r} failed: {exc!r}"
    if not callable(factory):
        return "factory", f"{target!r} is a {type(factory).__name__}, not a callable factory"
    try:
        pred = factory()
    except ImportError as exc:
        return "import", f"the factory {target!r} failed to import a dependency: {exc!r}"
    except Exception as exc:
        return "factory", f"calling the factory {target!r} raised {exc!r}"
    missing = [m for m in ("fit", "reset", "update") if not callable(getattr(pred, m, None))]
    if missing:
        return "factory", f"{target!r} returned a {type(pred).__name__} without {missing}"
    return "ok", pred


def _describe(pred: Any) -> dict[str, Any]:
    cfg = getattr(pred, "config", None)
    try:
        config = cfg.to_dict() if cfg is not None and hasattr(cfg, "to_dict") else None
    except Exception:
        config = None
    return {
        "name": str(getattr(pred, "name", "") or type(pred).__name__),
        "class": f"{type(pred).__module__}.{type(pred).__qualname__}",
        "config": config,
        "uses_label": bool(getattr(pred, "uses_label", False)),
    }


def _opt(a: Any) -> np.ndarray | None:
    return None if a is None else np.asarray(a, dtype=np.float64)


def _one_update(pred: Any, frame: Frame) -> tuple[Any, ...] | str:
    """(probs, mean, precision, forecast, ms) of one update, or an error text."""
    t0 = time.perf_counter()
    b = pred.update(frame)
    ms = (time.perf_counter() - t0) * 1e3
    if not isinstance(b, Belief):
        return f"update() returned a {type(b).__name__}, not a baselines.Belief"
    return (np.asarray(b.probs), _opt(b.mean), _opt(b.precision), _opt(b.forecast), ms)


def die_with_parent() -> None:
    """Linux: have the kernel send this process SIGTERM when its parent dies
    (``prctl(PR_SET_PDEATHSIG)``), so killing a leaderboard run leaves no worker or sandbox
    process behind blocked on its pipe. Elsewhere (or without libc) a no-op."""
    if not sys.platform.startswith("linux"):
        return
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGTERM), 0, 0, 0)  # 1: PDEATHSIG
    except (OSError, AttributeError):
        pass


class _Server:
    """The child's predictor and one method per call of the parent (see `_HANDLERS`)."""

    def __init__(self, pred: Any) -> None:
        self.pred = pred

    def build(self, spec: dict[str, Any]) -> Reply:
        """A warm child: a new predictor (built-ins only, see `SandboxedPredictor.rebuild`)."""
        try:
            status, value = build(spec)
        except MemoryError:
            status, value = "memory", "building the predictor ran out of memory"
        if status != "ok":
            return ("error", status, value)
        self.pred = value
        _seed_globals()
        return ("ok", _describe(value))

    def fit(self, dataset: Any) -> Reply:
        t0 = time.perf_counter()
        out = self.pred.fit(dataset)
        if out is not None and out is not self.pred:
            self.pred = out
        return ("ok", time.perf_counter() - t0)

    def _reset(self, layout: Any, start: int | None, prior: Any, label: int | None) -> None:
        self.pred.reset(layout, start=start, prior=prior)
        if label is not None:
            self.pred.set_label(label)

    def reset(self, layout: Any, start: int | None, prior: Any, label: int | None) -> Reply:
        self._reset(layout, start, prior, label)
        return ("ok", None)

    def update(self, t: float, hand: Any, joints: Any, angles: Any) -> Reply:
        out = _one_update(self.pred, Frame(t=t, hand=hand, joints=joints, arm_angles=angles))
        return ("error", "invalid_belief", out) if isinstance(out, str) else ("ok", out)

    def stream(
        self, layout: Any, start: int | None, prior: Any, label: int | None, frames: list
    ) -> Reply:
        """Trusted built-ins only: reset, then every frame of one reach, one at a time."""
        try:
            self._reset(layout, start, prior, label)
        except MemoryError:
            raise
        except Exception as exc:
            return ("error", "reset", f"reset() raised {exc!r}")
        outs: list[Any] = []
        for j, (t, hand, joints, angles) in enumerate(frames):
            try:
                out = _one_update(
                    self.pred, Frame(t=t, hand=hand, joints=joints, arm_angles=angles)
                )
            except MemoryError:
                raise
            except Exception as exc:
                return ("error", "update", f"update() raised {exc!r} on frame {j}")
            if isinstance(out, str):
                return ("error", "invalid_belief", f"{out} on frame {j}")
            outs.append(out)
        return ("ok", outs)


_HANDLERS: dict[str, Callable[..., Reply]] = {
    "build": _Server.build,
    "fit": _Server.fit,
    "reset": _Server.reset,
    "update": _Server.update,
    "stream": _Server.stream,
}


def _handle(server: _Server, op: str, args: tuple[Any, ...]) -> Reply:
    """Run one call; an exception becomes an error reply whose cause is the call's name."""
    handler = _HANDLERS.get(op)
    if handler is None:
        return ("error", "crash", f"unknown sandbox call {op!r}")
    try:
        return handler(server, *args)
    except MemoryError:
        return ("error", "memory", f"{op}() raised MemoryError")
    except Exception as exc:
        tb = traceback.format_exc(limit=-3)
        return ("error", op, f"{op}() raised {exc!r}\n{tb}")


def _set_limits(memory_mb: int) -> None:
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    os.environ.setdefault("MKL_NUM_THREADS", "1")
    if memory_mb > 0:
        import resource

        lim = int(memory_mb) << 20
        resource.setrlimit(resource.RLIMIT_AS, (lim, lim))


def child_main(conn: Connection, spec: dict[str, Any], memory_mb: int) -> None:
    """Entry point of the child: set limits, build, then serve calls until ``close``."""
    die_with_parent()
    _set_limits(memory_mb)
    try:
        status, value = build(spec)
    except MemoryError:
        status, value = "memory", "importing/building the predictor ran out of memory"
    if "torch" in sys.modules:  # one thread per submission (the machine is shared)
        try:
            sys.modules["torch"].set_num_threads(1)
        except Exception:
            pass
    _seed_globals()
    if status != "ok":
        conn.send(("error", status, value))
        return
    server = _Server(value)
    conn.send(("ok", _describe(value)))
    while True:
        try:
            msg = conn.recv()
        except EOFError:
            return
        if msg[0] == "close":
            return
        conn.send(_handle(server, msg[0], msg[1:]))
