"""Files: one atomic write, one JSON sanitiser and one file digest for the whole project.

An atomic write goes to a temporary file beside the target and is moved into place, so a
reader never sees a half-written file and a failed write leaves the old file untouched. The
modes are those `open()` would give, not the 0600 of a bare `tempfile.mkstemp`: a new file gets
0666 masked by the process umask (0644 under the usual umask 022, so a web server can serve the
board's page), and a file written over keeps its permission bits.
"""

from __future__ import annotations

import hashlib
import math
import os
import stat
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np


def _umask() -> int:
    """The process umask, read without changing it where Linux reports it (``Umask:`` in
    /proc/self/status, kernel >= 4.7): setting it to read it back would, for a moment, give
    files created by other threads the wrong mode."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def new_file_mode(path: str | os.PathLike[str]) -> int:
    """The permission bits a write to `path` gives, as `open(path, "w")` would: those of the
    existing file, else 0666 masked by the process umask."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return 0o666 & ~_umask()
    return st.st_mode & 0o777 if stat.S_ISREG(st.st_mode) else 0o666 & ~_umask()


@contextmanager
def atomic_open(
    path: str | os.PathLike[str], mode: str = "wb", *, overwrite: bool = True, fsync: bool = False
) -> Iterator[IO[Any]]:
    """Open a temporary file beside `path` for writing; on a clean exit it becomes `path`.

    Args:
        path: the final file; its folder is created if missing.
        mode: ``"wb"`` (bytes) or ``"w"`` (UTF-8 text).
        overwrite: False keeps an existing `path` as it is (the new content is dropped), and
            two writers racing for the same name cannot both win (a hard link is used where
            the file system has them).
        fsync: flush the data to disk before the move.

    The file's mode is `new_file_mode(path)`. On an exception inside the block the temporary
    file is removed and `path` is untouched.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_open mode must be 'wb' or 'w', not {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, **({"encoding": "utf-8"} if mode == "w" else {})) as fh:
            os.fchmod(fh.fileno(), new_file_mode(path))
            yield fh
            if fsync:
                fh.flush()
                os.fsync(fh.fileno())
        if overwrite:
            os.replace(tmp, path)
        else:
            _place_new(Path(tmp), path)
    finally:
        Path(tmp).unlink(missing_ok=True)


def _place_new(tmp: Path, path: Path) -> None:
    try:
        os.link(tmp, path)
    except FileExistsError:
        pass
    except OSError:  # no hard links on this file system
        if not path.exists():
            os.replace(tmp, path)


def atomic_write(
    path: str | os.PathLike[str], data: str | bytes, *, overwrite: bool = True, fsync: bool = False
) -> Path:
    """Write `data` (text as UTF-8, or bytes) to `path` atomically; returns the path.
    `overwrite` and `fsync` as in `atomic_open`."""
    with atomic_open(
        path, "w" if isinstance(data, str) else "wb", overwrite=overwrite, fsync=fsync
    ) as fh:
        fh.write(data)
    return Path(path)


def to_jsonable(
    value: Any, *, digits: int | None = None, fallback: Callable[[Any], Any] | None = None
) -> Any:
    """`value` as plain JSON types: numpy scalars and arrays to Python numbers and lists,
    tuples to lists, mapping keys to strings.

    Args:
        digits: round floats to this many decimals, write NaN/inf as None (strict JSON) and
            flatten arrays to lists of floats.
        fallback: called on any other object (its result is converted again); None keeps the
            object as it is.
    """

    def conv(v: Any) -> Any:
        if isinstance(v, bool | str) or v is None:
            return v
        if isinstance(v, np.integer | int):
            return int(v)
        if isinstance(v, np.floating | float):
            f = float(v)
            if digits is None:
                return f
            return round(f, digits) if math.isfinite(f) else None
        if isinstance(v, np.ndarray):
            if digits is not None:  # the leaderboard's records: flat lists of rounded floats
                return [conv(float(x)) for x in v.ravel()]
            return conv(v.tolist())
        if isinstance(v, Mapping):
            return {str(k): conv(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [conv(x) for x in v]
        if isinstance(v, np.bool_):
            return bool(v)
        return v if fallback is None else conv(fallback(v))

    return conv(value)


def file_sha256(path: str | os.PathLike[str]) -> str:
    """The SHA-256 (hex) of the bytes of the file at `path` (read in 1 MiB blocks)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(1 << 20):
            h.update(block)
    return h.hexdigest()
