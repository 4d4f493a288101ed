"""The checks every recorded file passes before and after it is read: an ``.npz`` archive's
inflated size and the physical bounds of its coordinates (this module imports no dataset code,
so `human_models.data` may call it)."""

from __future__ import annotations

import os
import zipfile
from typing import TYPE_CHECKING

import numpy as np

from human_models.errors import RecordedDataError

if TYPE_CHECKING:
    from human_models.data import ReachDataset

#: the most bytes the members of an ``.npz`` file may inflate to (read from the zip directory
#: before anything is decompressed), bytes
MAX_NPZ_BYTES = 1 << 30
#: the largest coordinate of a recorded reach (hand or joint), metres
MAX_COORDINATE_M = 100.0


def check_npz_size(path: str | os.PathLike[str], max_bytes: int | None = None) -> None:
    """Refuse an ``.npz`` whose members would inflate beyond `max_bytes` (default
    `MAX_NPZ_BYTES`; a zip bomb), from the sizes its zip directory declares
    (`zipfile.ZipInfo.file_size`; reading never yields more).

    Raises:
        RecordedDataError: the members are too large, or the file is not a zip archive.
    """
    try:
        with zipfile.ZipFile(path) as zf:
            infos = zf.infolist()
    except (OSError, zipfile.BadZipFile) as exc:
        raise RecordedDataError(path, "file", f"not a readable .npz archive ({exc})") from exc
    max_bytes = MAX_NPZ_BYTES if max_bytes is None else max_bytes
    total = sum(i.file_size for i in infos)
    if total > max_bytes:
        big = max(infos, key=lambda i: i.file_size)
        raise RecordedDataError(
            path,
            "archive",
            f"members inflate to {total / 2**20:.0f} MiB (largest {big.filename!r}: "
            f"{big.file_size / 2**20:.0f} MiB), over the cap of {max_bytes / 2**20:.0f} MiB; "
            "split the dataset into smaller files",
        )


def check_physical_bounds(ds: ReachDataset, path: str | os.PathLike[str]) -> None:
    """Refuse reaches with a hand or joint coordinate beyond `MAX_COORDINATE_M` (metres; NaN,
    a missing marker, is allowed).

    Raises:
        RecordedDataError: naming the reach, the field and the value.
    """
    for i, tr in enumerate(ds):
        for name, arr in (("hand", tr.hand), ("joints", tr.joints)):
            if arr is None or not arr.size:
                continue
            a = np.abs(np.asarray(arr, dtype=np.float64))
            worst = float(np.max(np.where(np.isnan(a), 0.0, a)))
            if worst > MAX_COORDINATE_M:
                raise RecordedDataError(
                    path,
                    f"trajectory {i}, field {name!r}",
                    f"a coordinate of {worst:.3g} m is beyond the physical bound of "
                    f"{MAX_COORDINATE_M:g} m; are the units metres (not millimetres)?",
                )
