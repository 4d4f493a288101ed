"""The sandbox's child process: build the predictor, then answer the parent's calls.

The child runs jailed (`leaderboard.trust.jail`). The parent
(`leaderboard.trust.sandbox.SandboxedPredictor`) sends pickled tuples ``(op, *args)``; each op has
one handler on `_Server` (`_HANDLERS`), whose reply is bytes of `leaderboard.trust.wire`: ``ok``
with a JSON value and float64 arrays, or ``error`` with ``{cause, detail}``, a cause of
`leaderboard.trust.failures.FAILURE_CAUSES` (an unknown one is reported as a crash by the parent).
Nothing the child sends is unpickled by the parent, and the child reports no timings of its own that
the parent trusts (the parent times every call).
``close`` or a closed pipe ends the child.
"""

from __future__ import annotations

import importlib
import importlib.util
import json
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
from leaderboard.trust import wire
from leaderboard.trust.child_policy import POLICY_HANDLERS
from leaderboard.trust.jail import die_with_parent
from leaderboard.trust.spec import make_builtin

__all__ = ["build", "child_main", "die_with_parent"]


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
    """A registered predictor (`leaderboard.trust.spec.make_builtin`)."""
    try:
        return "ok", make_builtin(spec)
    except Exception as exc:
        return "factory", f"building built-in {spec['target']!r} failed: {exc!r}"


def build(spec: dict[str, Any]) -> tuple[str, Any]:
    """Import the submission (cause ``import``) and call its factory (cause ``factory``):
    ``("ok", predictor)`` or ``(cause, detail)``."""
    target = spec["target"]
    _seed_globals()
    if target.startswith("builtin:"):
        return _build_builtin(spec)
    try:
        factory = _load_factory(target)
    except SystemExit as exc:
        return "exit", f"importing {target!r} raised SystemExit({exc.code!r})"
    except KeyboardInterrupt:
        return "interrupt", f"importing {target!r} raised KeyboardInterrupt"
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


#: largest JSON of a predictor's description the child sends (bytes); a larger config is dropped
INFO_CAP = 16 << 10


def _describe(pred: Any) -> dict[str, Any]:
    """name, class, config and uses_label as capped plain JSON (never an object of the
    submission: a config that does not convert is sent as None)."""
    from human_models.fileio import to_jsonable

    cfg = getattr(pred, "config", None)
    try:
        raw = cfg.to_dict() if cfg is not None and hasattr(cfg, "to_dict") else None
        text = json.dumps(to_jsonable(raw), allow_nan=False)
        config = json.loads(text) if len(text) <= INFO_CAP else None
    except Exception:
        config = None
    return {
        "name": str(getattr(pred, "name", "") or type(pred).__name__)[:200],
        "class": f"{type(pred).__module__}.{type(pred).__qualname__}"[:300],
        "config": config if isinstance(config, dict) else None,
        "uses_label": getattr(pred, "uses_label", False) is True,
    }


def _one_update(pred: Any, frame: Frame, prefix: str = "") -> dict[str, Any] | str:
    """The belief arrays of one update (named for `leaderboard.trust.wire`), or an error text."""
    b = pred.update(frame)
    if not isinstance(b, Belief):
        return f"update() returned a {type(b).__name__}, not a baselines.Belief"
    try:
        return wire.belief_arrays(b, prefix)
    except (TypeError, ValueError) as exc:
        return f"the belief does not convert to float64 arrays ({exc})"


class _Server:
    """The child's predictor and one method per call of the parent (see `_HANDLERS`); each
    returns the encoded reply (`leaderboard.trust.wire`)."""

    def __init__(self) -> None:
        self.pred: Any = None

    def echo(self, k: int, *frame: Any) -> bytes:
        """A reply shaped like an update's, answered by trusted code before the submission is
        imported: the parent calibrates its round-trip overhead on it."""
        Frame(t=frame[0], hand=frame[1], joints=frame[2], arm_angles=frame[3])
        return wire.encode("ok", None, {"probs": np.full(int(k), 1.0 / int(k))})

    def build(self, spec: dict[str, Any]) -> bytes:
        """Import the submission and build its predictor (a warm child: a new built-in one,
        see `SandboxedPredictor.rebuild`)."""
        try:
            status, value = build(spec)
        except MemoryError:
            status, value = "memory", "building the predictor ran out of memory"
        if "torch" in sys.modules:  # one thread per submission (the machine is shared)
            try:
                sys.modules["torch"].set_num_threads(1)
            except Exception:
                pass
        if status != "ok":
            return wire.encode_error(status, value)
        self.pred = value
        _seed_globals()
        return wire.encode("ok", _describe(value))

    def fit(self, dataset: Any) -> bytes:
        out = self.pred.fit(dataset)
        if out is not None and out is not self.pred:
            self.pred = out
        return wire.encode("ok")

    def _reset(self, layout: Any, start: int | None, prior: Any, label: int | None) -> None:
        self.pred.reset(layout, start=start, prior=prior)
        if label is not None:
            self.pred.set_label(label)

    def reset(self, layout: Any, start: int | None, prior: Any, label: int | None) -> bytes:
        self._reset(layout, start, prior, label)
        return wire.encode("ok")

    def update(self, t: float, hand: Any, joints: Any, angles: Any) -> bytes:
        out = _one_update(self.pred, Frame(t=t, hand=hand, joints=joints, arm_angles=angles))
        if isinstance(out, str):
            return wire.encode_error("invalid_belief", out)
        return wire.encode("ok", None, out)

    def stream(
        self, layout: Any, start: int | None, prior: Any, label: int | None, frames: list
    ) -> bytes:
        """Trusted built-ins only: reset, then every frame of one reach, one at a time. The
        reply carries each frame's belief (``"{j}.probs"``...) and its share of the compute
        time (the parent scales the shares to its own clock)."""
        try:
            self._reset(layout, start, prior, label)
        except MemoryError:
            raise
        except Exception as exc:
            return wire.encode_error("reset", f"reset() raised {exc!r}")
        arrays: dict[str, Any] = {}
        shares: list[float] = []
        for j, (t, hand, joints, angles) in enumerate(frames):
            t0 = time.perf_counter()
            try:
                out = _one_update(
                    self.pred, Frame(t=t, hand=hand, joints=joints, arm_angles=angles), f"{j}."
                )
            except MemoryError:
                raise
            except Exception as exc:
                return wire.encode_error("update", f"update() raised {exc!r} on frame {j}")
            shares.append(time.perf_counter() - t0)
            if isinstance(out, str):
                return wire.encode_error("invalid_belief", f"{out} on frame {j}")
            arrays.update(out)
        return wire.encode("ok", {"shares": shares}, arrays, n_beliefs=len(frames))


_HANDLERS: dict[str, Callable[..., bytes]] = {
    "echo": _Server.echo,
    "build": _Server.build,
    "fit": _Server.fit,
    "reset": _Server.reset,
    "update": _Server.update,
    "stream": _Server.stream,
    **POLICY_HANDLERS,  # a trained RL run (`leaderboard.trust.child_policy`)
}


def _handle(server: _Server, op: str, args: tuple[Any, ...]) -> bytes:
    """Run one call; an exception becomes an error reply whose cause is the call's name
    (``exit``/``interrupt`` for SystemExit/KeyboardInterrupt)."""
    handler = _HANDLERS.get(op)
    if handler is None:
        return wire.encode_error("crash", f"unknown sandbox call {op!r}")
    try:
        return handler(server, *args)
    except MemoryError:
        return wire.encode_error("memory", f"{op}() raised MemoryError")
    except SystemExit as exc:
        return wire.encode_error("exit", f"{op}() raised SystemExit({exc.code!r})")
    except KeyboardInterrupt:
        return wire.encode_error("interrupt", f"{op}() raised KeyboardInterrupt")
    except Exception as exc:
        tb = traceback.format_exc(limit=-3)
        return wire.encode_error(op, f"{op}() raised {exc!r}\n{tb}")


def child_main(conn: Connection, isolation: dict[str, bool]) -> None:
    """Serve the parent until ``close`` or a closed pipe: first a hello with the `isolation`
    facts of `leaderboard.trust.jail` (sent before any submission code is imported), then one
    reply per call. Every reply is bytes (`leaderboard.trust.wire`), never a pickle."""
    conn.send_bytes(wire.encode("ok", {"isolation": isolation}))
    server = _Server()
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):
            return
        if msg[0] == "close":
            return
        conn.send_bytes(_handle(server, msg[0], msg[1:]))
