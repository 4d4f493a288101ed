"""`load_recorded`: one entry point for the CSV, ``.npz`` and C3D readers."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

from human_models.data import ReachDataset
from human_models.errors import RecordedDataError
from human_models.layouts import Layout, get_layout
from human_models.recorded.c3d import read_c3d
from human_models.recorded.csv_format import read_csv
from human_models.recorded.dataset import build_dataset
from human_models.recorded.raw import SCALE_TO_M, UNITS, Units

Format = Literal["auto", "csv", "npz", "c3d"]
FORMATS: tuple[str, ...] = ("auto", "csv", "npz", "c3d")
_SUFFIX_FORMAT = {".csv": "csv", ".npz": "npz", ".c3d": "c3d"}


def _check_choice(value: Any, allowed: tuple[str, ...], what: str) -> None:
    if value not in allowed:
        raise ValueError(f"unknown {what} {value!r}; expected one of {allowed}")


def _check_kw(kw: Mapping[str, Any], allowed: tuple[str, ...], fmt: str) -> None:
    unknown = sorted(set(kw) - set(allowed))
    if unknown:
        raise TypeError(
            f"unexpected keyword(s) {unknown} for format {fmt!r}; allowed: {list(allowed)}"
        )


def _format_of(path: Path, format: str) -> str:
    if format != "auto":
        return format
    fmt = _SUFFIX_FORMAT.get(path.suffix.lower(), "")
    if not fmt:
        raise ValueError(
            f"cannot tell the format of {str(path)!r} from its suffix {path.suffix!r}; "
            f"pass format= one of {FORMATS[1:]}"
        )
    return fmt


def load_recorded(
    path: str | os.PathLike[str],
    *,
    layout: Layout | str | None = None,
    units: Units = "m",
    format: Format = "auto",  # the public keyword shadows the builtin
    marker_map: Mapping[str, str] | None = None,
    rate_hz: float | None = None,
    hand_side: Literal["right", "left"] = "right",
    name: str | None = None,
    **kw: Any,
) -> ReachDataset:
    """Read recorded reaches from a CSV, ``.npz`` or C3D file (formats:
    `human_models.recorded.csv_format`, `human_models.recorded.c3d`).

    Args:
        path: the file.
        layout: the layout (or its name) the reaches belong to; None fits one (`fit_layout`).
        units: length unit of the positions in the file (CSV; C3D files without ``POINT:UNITS``).
        format: ``auto`` picks by suffix (``.csv``, ``.npz``, ``.c3d``).
        marker_map: C3D only: marker label -> ``"hand"`` or a joint name.
        rate_hz: nominal rate stored in ``meta['rate_hz']`` (default: CSV median frame interval,
            C3D ``POINT:RATE``).
        hand_side: the reaching hand (fitted layout; C3D event contexts).
        name: name of the fitted layout (default ``"recorded"``); only without ``layout``.
        **kw: CSV: ``subject``, ``ignore_columns``. C3D: ``target``, ``segments``, ``start``,
            ``subject``.

    Raises:
        RecordedDataError: malformed file (names the file, line or field, and what was expected).
        ValueError: unknown ``units``/``format``/``hand_side``/layout, or inconsistent arguments.
        ImportError: a C3D file without ezc3d installed.
    """
    path = Path(path)
    _check_choice(units, UNITS, "units")
    _check_choice(format, FORMATS, "format")
    _check_choice(hand_side, ("right", "left"), "hand_side")
    if layout is not None:
        layout = get_layout(layout)
        if name is not None:
            raise ValueError("name= names a fitted layout; with layout= given, leave name None")
    if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a finite number > 0 (Hz), got {rate_hz!r}")
    fmt = _format_of(path, format)
    if not path.is_file():
        raise FileNotFoundError(f"no such file: {path}")
    if fmt != "c3d" and marker_map is not None:
        raise ValueError("marker_map applies to C3D files only")

    if fmt == "npz":
        _check_kw(kw, (), "npz")
        if units != "m":
            raise ValueError("a reach-envs .npz is in metres; units= applies to CSV and C3D")
        return _load_npz(path, layout)
    if fmt == "csv":
        _check_kw(kw, ("subject", "ignore_columns"), "csv")
        subject = str(kw.get("subject", "s0"))
        reaches = read_csv(path, SCALE_TO_M[units], subject, kw.get("ignore_columns", ()))
    else:
        _check_kw(kw, ("target", "segments", "start", "subject"), "c3d")
        reaches, rate_hz = read_c3d(path, SCALE_TO_M[units], marker_map, rate_hz, hand_side, kw)
    return build_dataset(path, fmt, units, reaches, layout, rate_hz, hand_side, name)


def _load_npz(path: Path, layout: Layout | None) -> ReachDataset:
    """The dataset saved at `path`; with `layout`, its targets are checked against it and the
    reaches and the dataset take that layout.

    Raises:
        RecordedDataError: a malformed file or a target outside `layout`.
    """
    ds = ReachDataset.load(path)
    if layout is None:
        return ds
    k = layout.n_targets
    for i, tr in enumerate(ds):
        if not 0 <= tr.target < k:
            raise RecordedDataError(
                path,
                f"trajectory {i}, field 'target'",
                f"target {tr.target} out of range for layout {layout.name!r} with {k} targets "
                f"(0..{k - 1})",
            )
    return ReachDataset([tr.replace(layout=layout.name) for tr in ds], layout, ds.meta)
