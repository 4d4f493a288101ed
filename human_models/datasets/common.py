"""What the dataset converters share: the rate check and the last step, reaches to a
`ReachDataset` with a layout fitted to them."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from human_models.data import ReachDataset, ReachTrajectory
from human_models.errors import RecordedDataError
from human_models.recorded import fit_layout
from human_models.recorded.npz import check_physical_bounds


def check_rate(rate_hz: float | None, default_hz: float) -> float:
    """`rate_hz` (Hz) checked finite and > 0, or `default_hz` when None."""
    if rate_hz is None:
        return default_hz
    if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a finite number > 0 (Hz), got {rate_hz!r}")
    return float(rate_hz)


def fitted_dataset(
    path: Path, name: str, trajs: list[ReachTrajectory], meta: dict[str, Any]
) -> ReachDataset:
    """The reaches with a right-hand ``bins`` layout named `name` fitted to them (`fit_layout`),
    their coordinates checked against the physical bound (`check_physical_bounds`).

    Raises:
        RecordedDataError: no reach, or reaches no layout can be fitted to.
    """
    if not trajs:
        raise RecordedDataError(path, "reaches", "the file holds no reach to any target")
    try:
        layout = fit_layout(trajs, name=name, hand_side="right")
    except ValueError as exc:
        raise RecordedDataError(path, "targets", f"cannot fit a layout ({exc})") from exc
    ds = ReachDataset(trajs, layout, {"source": "dataset", "dataset": name, **meta})
    check_physical_bounds(ds, path)
    return ds
