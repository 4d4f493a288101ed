"""The child → parent byte protocol of the sandbox: a small JSON header and raw float64 buffers.

A message is ``uint32 header length | JSON header | buffers``. The header is
``{"s": status, "v": value, "a": [[name, shape], ...]}``: ``status`` is ``"ok"`` or
``"error"``, ``value`` plain JSON, and each named array is a little-endian float64 buffer of
that shape, in order. The parent reads a message with `read_frame`: a deadline on every
byte (a partial frame is a timeout) and a cap (a message over it is refused before its body is
read); `decode` rebuilds the arrays
with `np.frombuffer`: nothing the child sends is ever unpickled, so no object of the child can
run code in the parent. `belief_parts` then checks the arrays of one belief against the
contract's fixed, bounded shapes (`baselines.base.Belief`).

The parent → child direction stays pickled (the parent is trusted).
"""

from __future__ import annotations

import json
import os
import select
import struct
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

#: largest JSON header of a message without beliefs (bytes); each belief adds `HEADER_PER_BELIEF`
HEADER_CAP = 64 << 10
#: header bytes allowed per belief of a message (its array names, shapes and time share)
HEADER_PER_BELIEF = 160
#: longest forecast (frames) a belief may carry; FST-Trans's paper horizon is 100
MAX_FORECAST_STEPS = 256
#: longest error text a child sends (characters)
DETAIL_CAP = 4000
#: the largest (K) a belief may have (far above every layout)
MAX_TARGETS = 1024
_LEN = struct.Struct("<I")
#: the frame headers of `multiprocessing.connection` (a big-endian int32, -1 then a uint64)
_FRAME, _FRAME_LONG = struct.Struct("!i"), struct.Struct("!Q")
_PARTS = ("probs", "mean", "precision", "forecast")


class WireError(ValueError):
    """A child's message breaks the byte protocol (malformed, oversized, wrong shapes)."""


@dataclass(frozen=True)
class Message:
    """One decoded child message.

    Attributes:
        status: ``"ok"`` or ``"error"``.
        value: the JSON value of the header.
        arrays: the float64 arrays by name.
    """

    status: str
    value: Any
    arrays: dict[str, np.ndarray]


class FrameTooLarge(WireError):
    """A frame announces more bytes than the reply may have (refused before its body)."""


def _read_exact(fd: int, n: int, deadline: float) -> bytes:
    """`n` bytes from `fd` by `deadline` (``time.monotonic``); `TimeoutError` when it
    passes first (a partial read included), `EOFError` when the peer closes."""
    parts: list[bytes] = []
    while n > 0:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([fd], [], [], left)[0]:
            raise TimeoutError("the deadline passed before the reply was complete")
        chunk = os.read(fd, min(n, 1 << 20))
        if not chunk:
            raise EOFError("the child closed its end")
        parts.append(chunk)
        n -= len(chunk)
    return b"".join(parts)


def read_frame(fd: int, cap: int, deadline: float) -> bytes:
    """The next frame a `multiprocessing.connection.Connection` sent on socket `fd`, of at most
    `cap` bytes, complete by `deadline` (``time.monotonic`` seconds). Raises `TimeoutError`
    (a partial frame counts: a child that announces 100 bytes and sends 10 times out),
    `EOFError` (closed) or `FrameTooLarge` (refused before the body is read)."""
    (size,) = _FRAME.unpack(_read_exact(fd, _FRAME.size, deadline))
    if size == -1:
        (size,) = _FRAME_LONG.unpack(_read_exact(fd, _FRAME_LONG.size, deadline))
    if size < 0 or size > cap:
        raise FrameTooLarge(f"a frame of {size} bytes exceeds the {cap}-byte cap")
    return _read_exact(fd, size, deadline)


def header_cap(n_beliefs: int = 0) -> int:
    """Largest header (bytes) of a message carrying `n_beliefs` beliefs."""
    return HEADER_CAP + HEADER_PER_BELIEF * max(0, n_beliefs)


def message_cap(n_beliefs: int = 0, n_targets: int = MAX_TARGETS) -> int:
    """Largest message (bytes) carrying `n_beliefs` beliefs of `n_targets` targets."""
    per = n_targets + 3 + 9 + MAX_FORECAST_STEPS * 13 * 3
    return _LEN.size + header_cap(n_beliefs) + 8 * per * max(0, n_beliefs)


def encode(
    status: str, value: Any = None, arrays: Mapping[str, Any] | None = None, n_beliefs: int = 0
) -> bytes:
    """One message: `value` as JSON, every array of `arrays` as float64 (None entries are
    left out); its header at most `header_cap(n_beliefs)` bytes. Raises `TypeError`/`ValueError`
    if `value` is not plain JSON or an array does not convert to float64."""
    bufs: list[bytes] = []
    spec: list[list[Any]] = []
    for name, arr in (arrays or {}).items():
        if arr is None:
            continue
        a = np.ascontiguousarray(arr, dtype="<f8")
        spec.append([name, list(a.shape)])
        bufs.append(a.tobytes())
    head = json.dumps({"s": status, "v": value, "a": spec}, separators=(",", ":")).encode()
    if len(head) > header_cap(n_beliefs):
        raise ValueError(f"message header of {len(head)} bytes exceeds the cap")
    return b"".join([_LEN.pack(len(head)), head, *bufs])


def encode_error(cause: str, detail: str) -> bytes:
    """An error message (`detail` cut to `DETAIL_CAP` characters)."""
    return encode("error", {"cause": str(cause), "detail": str(detail)[:DETAIL_CAP]})


def _shape(raw: Any) -> tuple[int, ...]:
    if not isinstance(raw, list) or len(raw) > 4:
        raise WireError("an array shape must be a list of at most 4 sizes")
    if not all(isinstance(n, int) and not isinstance(n, bool) and 0 <= n < 1 << 24 for n in raw):
        raise WireError("array sizes must be integers in [0, 2**24)")
    return tuple(raw)


def decode(buf: bytes, n_beliefs: int = 0) -> Message:
    """The message in `buf` (a header of at most `header_cap(n_beliefs)` bytes); raises
    `WireError` naming what is malformed."""
    if len(buf) < _LEN.size:
        raise WireError(f"message of {len(buf)} bytes has no header")
    (n,) = _LEN.unpack_from(buf)
    cap = header_cap(n_beliefs)
    if n > cap or n > len(buf) - _LEN.size:
        raise WireError(f"header length {n} exceeds the message or the {cap}-byte cap")
    try:
        head = json.loads(buf[_LEN.size : _LEN.size + n])
    except (ValueError, RecursionError) as exc:
        raise WireError(f"header is not valid JSON: {exc}") from None
    if not isinstance(head, dict) or head.get("s") not in ("ok", "error"):
        raise WireError("header must be an object with status 'ok' or 'error'")
    specs = head.get("a", [])
    if not isinstance(specs, list):
        raise WireError("header field 'a' must be a list of [name, shape]")
    arrays: dict[str, np.ndarray] = {}
    pos = _LEN.size + n
    for item in specs:
        if not (isinstance(item, list) and len(item) == 2 and isinstance(item[0], str)):
            raise WireError("each array spec must be [name, shape]")
        shape = _shape(item[1])
        size = int(np.prod(shape, dtype=np.int64)) * 8
        if pos + size > len(buf) or item[0] in arrays:
            raise WireError(f"array {item[0]!r} overruns the message or repeats a name")
        flat = np.frombuffer(buf, dtype="<f8", count=size // 8, offset=pos)
        arrays[item[0]] = flat.reshape(shape).copy()  # writable, independent of `buf`
        pos += size
    if pos != len(buf):
        raise WireError(f"{len(buf) - pos} trailing bytes after the arrays")
    return Message(head["s"], head.get("v"), arrays)


def belief_arrays(belief: Any, prefix: str = "") -> dict[str, np.ndarray | None]:
    """The arrays of a `baselines.base.Belief` as named float64 arrays (child side)."""
    return {prefix + p: _opt(getattr(belief, p, None)) for p in _PARTS}


def _opt(a: Any) -> np.ndarray | None:
    return None if a is None else np.asarray(a, dtype=np.float64)


def belief_parts(
    arrays: Mapping[str, np.ndarray], k: int, prefix: str = ""
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
    """(probs, mean, precision, forecast) of one belief, shapes checked: probs (K,), mean
    (2,)/(3,), precision (d, d) with d the mean's size, forecast (F, 13, 3) or (F, 3) with
    1 <= F <= `MAX_FORECAST_STEPS`. Raises `WireError`."""
    probs = arrays.get(prefix + "probs")
    if probs is None:
        raise WireError("the belief has no probs")
    if probs.shape != (k,):
        raise WireError(f"Belief.probs has shape {probs.shape}, expected ({k},)")
    mean, prec, fc = (arrays.get(prefix + p) for p in _PARTS[1:])
    if mean is not None and mean.shape not in ((2,), (3,)):
        raise WireError(f"Belief.mean has shape {mean.shape}, expected (2,) or (3,)")
    if prec is not None:
        d = mean.shape[0] if mean is not None else prec.shape[0]
        if prec.shape != (d, d) or d not in (2, 3):
            raise WireError(f"Belief.precision has shape {prec.shape}, expected ({d}, {d})")
    if fc is not None and not (
        fc.ndim in (2, 3)
        and 1 <= fc.shape[0] <= MAX_FORECAST_STEPS
        and fc.shape[1:] in ((13, 3), (3,))
    ):
        raise WireError(
            f"Belief.forecast has shape {fc.shape}, expected (F, 13, 3) or (F, 3) with "
            f"1 <= F <= {MAX_FORECAST_STEPS}"
        )
    return probs, mean, prec, fc


def describe_fields(value: Any) -> dict[str, Any]:
    """The child's description of its predictor, as plain types of the expected kinds."""
    v = value if isinstance(value, dict) else {}
    config = v.get("config")
    return {
        "name": str(v.get("name", ""))[:200],
        "class": str(v.get("class", ""))[:300],
        "config": config if isinstance(config, dict) else None,
        "uses_label": v.get("uses_label") is True,
    }


def stream_latencies_ms(value: Any, n: int, total_s: float) -> list[float]:
    """Per-frame latencies (ms) of a streamed reach: the parent's `total_s` for the whole reach,
    shared out in proportion to the child's per-frame compute times (evenly when those are
    missing or malformed). Only trusted built-ins stream."""
    shares = value.get("shares") if isinstance(value, dict) else None
    arr = np.asarray(shares if isinstance(shares, list) else [], dtype=np.float64)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr < 0) or arr.sum() <= 0:
        arr = np.ones(n)
    return list(arr / arr.sum() * total_s * 1e3)
