"""Files: one atomic write, one JSON sanitiser and one file digest for the whole project.

An atomic write goes to a temporary file beside the target and is moved into place, so a
reader never sees a half-written file and a failed write leaves the old file untouched. The
modes are those `open()` would give, not the 0600 of a bare `tempfile.mkstemp`: a new file gets
0666 masked by the process umask (0644 under the usual umask 022, so a web server can serve the
board's page), and a file written over keeps its permission bits.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import stat
import tempfile
from collections.abc import Callable, Iterator, Mapping
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import IO, Any, BinaryIO, Literal, TextIO, overload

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


@overload
def atomic_open(
    path: str | os.PathLike[str],
    mode: Literal["wb"] = "wb",
    *,
    overwrite: bool = True,
    fsync: bool = False,
    file_mode: int | None = None,
) -> AbstractContextManager[BinaryIO]: ...
@overload
def atomic_open(
    path: str | os.PathLike[str],
    mode: Literal["w"],
    *,
    overwrite: bool = True,
    fsync: bool = False,
    file_mode: int | None = None,
) -> AbstractContextManager[TextIO]: ...
@overload
def atomic_open(
    path: str | os.PathLike[str],
    mode: str,
    *,
    overwrite: bool = True,
    fsync: bool = False,
    file_mode: int | None = None,
) -> AbstractContextManager[IO[Any]]: ...
@contextmanager
def atomic_open(
    path: str | os.PathLike[str],
    mode: str = "wb",
    *,
    overwrite: bool = True,
    fsync: bool = False,
    file_mode: int | None = None,
) -> Iterator[Any]:  # the overloads above type the handle by `mode`
    """Open a temporary file beside `path` for writing; on a clean exit it becomes `path`.

    Args:
        path: the final file; its folder is created if missing.
        mode: ``"wb"`` (bytes) or ``"w"`` (UTF-8 text).
        overwrite: False keeps an existing `path` as it is (the new content is dropped), and
            two writers racing for the same name cannot both win (a hard link is used where
            the file system has them).
        fsync: flush the data to disk before the move.
        file_mode: the file's permission bits (e.g. ``0o600`` for a private cache file).

    The file's mode is `file_mode`, else `new_file_mode(path)`. On an exception inside the
    block the temporary file is removed and `path` is untouched.
    """
    if mode not in ("wb", "w"):
        raise ValueError(f"atomic_open mode must be 'wb' or 'w', not {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode, encoding="utf-8" if mode == "w" else None) as fh:
            os.fchmod(fh.fileno(), new_file_mode(path) if file_mode is None else file_mode)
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
    path: str | os.PathLike[str],
    data: str | bytes,
    *,
    overwrite: bool = True,
    fsync: bool = False,
    file_mode: int | None = None,
) -> Path:
    """Write `data` (text as UTF-8, or bytes) to `path` atomically; returns the path.
    `overwrite`, `fsync` and `file_mode` as in `atomic_open`."""
    kind = "w" if isinstance(data, str) else "wb"
    with atomic_open(path, kind, overwrite=overwrite, fsync=fsync, file_mode=file_mode) as fh:
        fh.write(data)
    return Path(path)


def save_figure(fig: Any, path: str | os.PathLike[str], **savefig: Any) -> Path:
    """Save a matplotlib figure to `path` atomically (its folder created; the format from the
    suffix, PNG without one), with `savefig`'s keywords (e.g. ``dpi``); returns the path. A
    failed save leaves no partial file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_open(path, "wb") as fh:
        fig.savefig(fh, format=fmt, **savefig)
    return path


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


# -- bounded reads of files a submitter controls ----------------------------------------------

#: deepest nesting of JSON read from a submitted file (run configs, NPZ headers)
MAX_JSON_DEPTH = 64


class BoundedReadError(ValueError):
    """A file refused before (or instead of) reading it whole: too large, too deep, or a path
    that leaves its folder. The message names the file and the fix."""


def check_size(path: str | os.PathLike[str], cap: int, fix: str) -> int:
    """The size (bytes) of the regular file `path`, or `BoundedReadError` when it is larger
    than `cap` bytes (its size as declared by the file system: a sparse file counts whole)."""
    st = os.stat(path)
    if not stat.S_ISREG(st.st_mode):
        raise BoundedReadError(f"{path}: not a regular file; {fix}")
    if st.st_size > cap:
        raise BoundedReadError(
            f"{path}: {st.st_size} bytes, more than the {cap}-byte limit for this file; {fix}"
        )
    return int(st.st_size)


def confined(root: str | os.PathLike[str], rel: str, fix: str) -> Path:
    """The file `rel` inside the folder `root`: refused (`BoundedReadError`) when `rel` is
    absolute, holds ``..``, or resolves (through symbolic links) outside `root`."""
    parts = Path(rel).parts
    if Path(rel).is_absolute() or ".." in parts or not parts:
        raise BoundedReadError(
            f"{rel!r}: a path in a run folder must be relative and stay inside it; {fix}"
        )
    base = Path(root).resolve()
    path = (base / rel).resolve()
    if base not in path.parents:
        raise BoundedReadError(f"{rel!r}: leads outside {base} (a symbolic link?); {fix}")
    return path


def json_depth(text: str | bytes) -> int:
    """The deepest nesting of ``[`` and ``{`` in the JSON `text` (strings skipped)."""
    raw = text.encode() if isinstance(text, str) else text
    depth = deepest = 0
    in_str = esc = False
    for byte in raw:
        if in_str:
            if esc:
                esc = False
            elif byte == 0x5C:
                esc = True
            elif byte == 0x22:
                in_str = False
        elif byte == 0x22:
            in_str = True
        elif byte in (0x5B, 0x7B):
            depth += 1
            deepest = max(deepest, depth)
        elif byte in (0x5D, 0x7D):
            depth -= 1
    return deepest


def loads_bounded(text: str | bytes, where: str, fix: str, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """`json.loads(text)` refusing (`BoundedReadError`) more than `max_depth` levels of
    nesting, before the parser recurses."""
    if json_depth(text) > max_depth:
        raise BoundedReadError(f"{where}: JSON nested deeper than {max_depth} levels; {fix}")
    try:
        return json.loads(text)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        raise BoundedReadError(f"{where}: corrupted JSON ({exc}); {fix}") from None


def read_json_bounded(path: str | os.PathLike[str], cap: int, fix: str) -> Any:
    """The JSON file `path`, its size checked against `cap` bytes first and its nesting
    against `MAX_JSON_DEPTH` (`BoundedReadError` naming the file and the fix)."""
    check_size(path, cap, fix)
    with open(path, "rb") as fh:
        raw = fh.read(cap + 1)
    return loads_bounded(raw, str(path), fix)


def check_folder(path: str | os.PathLike[str], max_bytes: int, max_files: int, fix: str) -> int:
    """The total size (bytes) of the regular files below `path` (symbolic links not
    followed); `BoundedReadError` as soon as it exceeds `max_bytes` or the count of entries
    exceeds `max_files` (the walk stops there: a huge folder costs no more than the caps), or
    at a hard link (a regular file with more than one name: it may be another owner's file,
    which a snapshot made with the operator's rights would carry into the folder)."""
    total = entries = 0
    for here, dirs, files in os.walk(path):
        for name in dirs + files:
            entries += 1
            if entries > max_files:
                raise BoundedReadError(f"{path}: more than {max_files} files and folders; {fix}")
            full = os.path.join(here, name)
            st = os.lstat(full)
            if stat.S_ISREG(st.st_mode):
                if st.st_nlink > 1:
                    raise BoundedReadError(
                        f"{full}: a hard link ({st.st_nlink} names for one file); only a "
                        "folder's own files are read: replace it with a copy "
                        "(cp --remove-destination SOURCE FILE)"
                    )
                total += st.st_size
                if total > max_bytes:
                    raise BoundedReadError(f"{path}: more than {max_bytes} bytes of files; {fix}")
    return total
