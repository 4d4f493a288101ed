"""Fetching a public dataset's file into the data folder, checksum first, and loading it.

Files go to ``$REACH_ENVS_DATA/<name>/<file>`` (default ``~/.cache/reach-envs``). A download or
a copy streams into a temporary file beside the destination while its SHA-256 is computed; only a
file with the pinned digest is moved into place (atomically), a wrong one is deleted and never
parsed. `load_dataset` checks the digest again before its converter reads a byte of content.
"""

from __future__ import annotations

import hashlib
import os
import urllib.error
import urllib.request
from pathlib import Path
from typing import IO

from human_models.data import ReachDataset
from human_models.datasets.registry import (
    ChecksumError,
    DatasetEntry,
    DatasetError,
    DatasetMissingError,
    DownloadError,
    get_entry,
)
from human_models.fileio import atomic_open, file_sha256

#: The environment variable naming the data folder.
DATA_ENV = "REACH_ENVS_DATA"
#: A download or copy larger than this (bytes) is refused: no pinned file comes near it.
MAX_FILE_BYTES = 1 << 30
_CHUNK = 1 << 20


def data_home() -> Path:
    """The data folder: ``$REACH_ENVS_DATA``, else ``~/.cache/reach-envs``."""
    env = os.environ.get(DATA_ENV, "").strip()
    return Path(env).expanduser() if env else Path.home() / ".cache" / "reach-envs"


def dataset_path(name: str) -> Path:
    """Where dataset `name`'s file lives: ``data_home() / name / <file name>``."""
    entry = get_entry(name)
    return data_home() / entry.name / entry.filename


def verify(name: str, path: str | os.PathLike[str] | None = None) -> Path:
    """Check that the file at `path` (default: `dataset_path`) has the pinned SHA-256.

    Raises:
        DatasetMissingError: no file there.
        ChecksumError: another digest (the message says how to fetch the right file).
    """
    entry = get_entry(name)
    path = Path(path) if path is not None else dataset_path(name)
    if not path.is_file():
        raise DatasetMissingError(_missing_message(entry, path))
    got = file_sha256(path)
    if got != entry.sha256:
        raise ChecksumError(
            f"{path}: SHA-256 {got} is not the pinned {entry.sha256} of {entry.name!r}; the file "
            f"is not used. Delete it and run `reach-envs fetch {entry.name}` (or download "
            f"{entry.url} and run `reach-envs fetch {entry.name} --from PATH`)"
        )
    return path


def fetch(
    name: str, *, source: str | os.PathLike[str] | None = None, timeout_s: float = 60.0
) -> Path:
    """Put dataset `name`'s verified file in the data folder and return its path.

    Args:
        source: a file downloaded by hand (copied, not moved); None downloads the pinned URL.
            A file already in place with the right digest is kept and nothing is downloaded.
        timeout_s: the download's socket time-out (seconds).

    Raises:
        ChecksumError: the downloaded or given file has another SHA-256 (nothing is kept).
        DownloadError: the download failed; the message names the URL and ``--from``.
        DatasetError: `source` is not a file, or a file beyond `MAX_FILE_BYTES`.
    """
    entry = get_entry(name)
    dest = dataset_path(name)
    if source is None and dest.is_file() and file_sha256(dest) == entry.sha256:
        return dest
    dest.parent.mkdir(parents=True, exist_ok=True)
    if source is not None:
        src = Path(source).expanduser()
        if not src.is_file():
            raise DatasetError(f"--from {str(src)!r}: no such file; give the downloaded file")
        with open(src, "rb") as fh:
            _write_verified(entry, fh, dest, str(src))
        return dest
    try:
        with urllib.request.urlopen(entry.url, timeout=timeout_s) as resp:
            _write_verified(entry, resp, dest, entry.url)
    except (urllib.error.URLError, TimeoutError, ConnectionError) as exc:
        reason = getattr(exc, "reason", exc)
        raise DownloadError(
            f"cannot download {entry.name!r} from {entry.url} ({reason}). Without a network, "
            f"download that file by hand and run `reach-envs fetch {entry.name} --from PATH`, "
            f"or place it at {dest}"
        ) from exc
    return dest


def _write_verified(entry: DatasetEntry, src: IO[bytes], dest: Path, origin: str) -> None:
    """Stream `src` to a temporary file beside `dest`, hashing; keep it as `dest` only when the
    digest is the pinned one (else the temporary file is removed and `ChecksumError` raised)."""
    h, size = hashlib.sha256(), 0
    with atomic_open(dest, "wb") as out:
        while chunk := src.read(_CHUNK):
            size += len(chunk)
            if size > MAX_FILE_BYTES:
                raise DatasetError(
                    f"{origin}: more than {MAX_FILE_BYTES} bytes, far beyond the pinned "
                    f"{entry.name!r} file; nothing was kept"
                )
            h.update(chunk)
            out.write(chunk)
        if h.hexdigest() != entry.sha256:
            raise ChecksumError(
                f"{origin}: SHA-256 {h.hexdigest()} is not the pinned {entry.sha256} of "
                f"{entry.name!r}; the file was refused and nothing was kept. Download "
                f"{entry.url} exactly (the file at that commit) and run "
                f"`reach-envs fetch {entry.name} --from PATH`"
            )


def _missing_message(entry: DatasetEntry, path: Path) -> str:
    return (
        f"dataset {entry.name!r} is not fetched: no file at {path}. Run "
        f"`reach-envs fetch {entry.name}` (offline: download {entry.url} by hand and run "
        f"`reach-envs fetch {entry.name} --from PATH`)"
    )


def load_dataset(name: str, *, rate_hz: float | None = None) -> ReachDataset:
    """Dataset `name` as a `ReachDataset` (metres, seconds, a fitted layout): its file's SHA-256
    is checked first, then the converter reads it.

    Args:
        rate_hz: the frame rate (Hz) to use instead of the card's (see the dataset card).

    Raises:
        DatasetMissingError: the file is not fetched (the message gives the fetch command).
        ChecksumError: the file is not the pinned one (it is not parsed).
        RecordedDataError: the file's content is not as the converter expects.
    """
    entry = get_entry(name)
    path = verify(name)
    return entry.convert(path, rate_hz)
