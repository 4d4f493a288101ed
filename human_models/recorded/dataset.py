"""From the reaches of a file (any format) to a `ReachDataset`: labels to indices, rate, layout."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from human_models.data import ReachDataset, ReachTrajectory
from human_models.errors import RecordedDataError
from human_models.layouts import Layout
from human_models.recorded.fit import fit_layout
from human_models.recorded.raw import RawReach


def build_dataset(
    path: Path,
    fmt: str,
    units: str,
    reaches: list[RawReach],
    layout: Layout | None,
    rate_hz: float | None,
    hand_side: str,
    name: str | None,
) -> ReachDataset:
    """The dataset of `reaches` read from `path`: checked against `layout`, or with a layout fitted
    to them (`fit_layout`, named `name`); `rate_hz` None infers it (median frame interval).

    Raises:
        RecordedDataError: a target or start label outside `layout`, a reach `ReachTrajectory`
            rejects, or reaches no layout can be fitted to.
    """
    targets, tnames = _resolve_targets(path, reaches, layout)
    starts = _resolve_starts(path, reaches, layout)
    rate_hz = _rate(path, reaches) if rate_hz is None else rate_hz
    layout_name = layout.name if layout is not None else (name or "recorded")
    trajs = [
        _trajectory(path, r, k, tname, s, float(rate_hz), layout_name)
        for r, k, tname, s in zip(reaches, targets, tnames, starts, strict=True)
    ]
    fitted = layout is None
    if layout is None:
        try:
            layout = fit_layout(trajs, name=layout_name, hand_side=hand_side)  # type: ignore[arg-type]
        except ValueError as exc:
            raise RecordedDataError(
                path, "target", f"cannot fit a layout ({exc}); pass layout="
            ) from exc
    meta = {
        "source": "recorded",
        "file": str(path),
        "format": fmt,
        "units": units,
        "layout_fitted": fitted,
    }
    return ReachDataset(trajs, layout, meta)


def _as_int(s: str) -> int | None:
    try:
        return int(s)
    except ValueError:
        return None


def _names_hint(names: Sequence[str]) -> str:
    return str(list(names)) if len(names) <= 12 else f"{list(names[:10])} ... ({len(names)} names)"


def _layout_target(path: Path, r: RawReach, layout: Layout) -> int:
    """Index in `layout` of the target label of `r` (a name of the layout or an index)."""
    if r.target in layout.target_names:
        return layout.target_names.index(r.target)
    k = layout.n_targets
    v = _as_int(r.target)
    if v is None:
        raise RecordedDataError(
            path,
            r.where,
            f"unknown target name {r.target!r} for layout {layout.name!r}; expected an "
            f"index 0..{k - 1} or one of {_names_hint(layout.target_names)}",
        )
    if not 0 <= v < k:
        raise RecordedDataError(
            path,
            r.where,
            f"target {v} out of range for layout {layout.name!r} with {k} targets (0..{k - 1})",
        )
    return v


def _resolve_targets(
    path: Path, reaches: list[RawReach], layout: Layout | None
) -> tuple[list[int], list[str]]:
    """Target index and name of every reach. Without a layout the distinct labels are numbered
    in sorted order (numeric order when all are integers, named ``target_<n>``)."""
    if layout is not None:
        idx = [_layout_target(path, r, layout) for r in reaches]
        return idx, [layout.target_names[i] for i in idx]
    labels = sorted({r.target for r in reaches})
    if all(_as_int(s) is not None for s in labels):
        order = sorted(labels, key=int)
        names = {s: f"target_{int(s)}" for s in order}
    else:
        order, names = labels, {s: s for s in labels}
    pos = {s: i for i, s in enumerate(order)}
    return [pos[r.target] for r in reaches], [names[r.target] for r in reaches]


def _resolve_starts(path: Path, reaches: list[RawReach], layout: Layout | None) -> list[int]:
    """Start index of every reach: checked against `layout`, else the distinct start labels
    numbered 0..S-1 in sorted order (-1 stays free)."""
    starts = [r.start for r in reaches]
    if layout is None:
        pos = {s: i for i, s in enumerate(sorted({s for s in starts if s >= 0}))}
        return [pos.get(s, -1) for s in starts]
    for r in reaches:
        if r.start >= layout.n_starts:
            raise RecordedDataError(
                path,
                r.where.replace("'target'", "'start'"),
                f"start {r.start} out of range for layout {layout.name!r} with "
                f"{layout.n_starts} starts (0..{layout.n_starts - 1}, or -1 for free)",
            )
    return starts


def _rate(path: Path, reaches: list[RawReach]) -> float:
    """Frames per second from the median frame interval of all reaches."""
    dts = np.concatenate([np.diff(r.t) for r in reaches])
    if dts.size == 0:
        raise RecordedDataError(
            path, "t", "cannot infer the rate from one-frame trajectories; pass rate_hz="
        )
    return float(1.0 / np.median(dts))


def _trajectory(
    path: Path, r: RawReach, target: int, target_name: str, start: int, rate_hz: float, layout: str
) -> ReachTrajectory:
    """`r` as a `ReachTrajectory`, its clock shifted to start at 0 (``meta['t0_s']``)."""
    t0 = float(r.t[0])
    meta = {
        "source": "recorded",
        "file": path.name,
        "trajectory_id": r.rid,
        "rate_hz": rate_hz,
        "t0_s": t0,
        "target_name": target_name,
        "clean": False,
    }
    try:
        return ReachTrajectory(
            t=r.t - t0,
            hand=r.hand,
            joints=r.joints,
            arm_angles=r.arm_angles,
            target=target,
            start=start,
            subject=r.subject,
            layout=layout,
            meta=meta,
        )
    except ValueError as exc:
        raise RecordedDataError(path, f"trajectory {r.rid!r}", str(exc)) from exc
