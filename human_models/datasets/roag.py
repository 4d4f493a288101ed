"""Converter of ``roag`` (``all_participants_data.zip``) to a `ReachDataset`.

The archive holds one CSV per participant, ``pNN_h_complete_data.csv`` (a header row, then one
row per frame). Columns read: the hand marker ``h_Wrist_Mid_x/y/z`` (``h_Wrist_x/y/z`` where a
file has no mid-wrist marker), ``interval_label`` (the goal 1-49 of the reach; consecutive rows
with one label are one reach; 0 or empty between reaches) and ``goal_x/y/z``; positions in mm.
Other columns (shoulder, elbow, joint angles) are not read. The files state no sample rate:
frames are taken at `ROAG_RATE_HZ`, an assumption (``rate_hz=`` sets another).
"""

from __future__ import annotations

import csv
import dataclasses
import io
import itertools
import re
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import numpy as np

from human_models.data import ReachDataset, ReachTrajectory
from human_models.datasets.common import check_rate, fitted_dataset
from human_models.errors import RecordedDataError

#: Assumed frame rate (Hz): not stated in the files, the README or the repository's code.
ROAG_RATE_HZ = 100.0
#: Metres per unit of the files' positions (mm).
MM_TO_M = 0.001
#: Recorded goals closer than this (mm) are one target; a reach's goal may vary this much.
GOAL_TOLERANCE_MM = 1.0
#: The hand marker columns' prefixes, in order of preference.
HAND_MARKERS: tuple[str, ...] = ("h_Wrist_Mid", "h_Wrist")
MEMBER = re.compile(r"(?:^|/)p(\d+)_h_complete_data\.csv$", re.IGNORECASE)
_GOAL = ("goal_x", "goal_y", "goal_z")


@dataclass(frozen=True)
class _Table:
    """One participant's frames: (N,) labels (NaN: empty), (N, 3) hand and goal in mm, the
    (N,) line of each row, and the hand marker read."""

    subject: str
    member: str
    labels: np.ndarray
    hand: np.ndarray
    goal: np.ndarray
    lines: np.ndarray
    marker: str


@dataclass(frozen=True)
class _Reach:
    table: _Table
    label: int
    rows: slice
    goal_mm: np.ndarray


def convert(path: Path, rate_hz: float | None = None) -> ReachDataset:
    """The reaches of the verified archive `path` (mm -> m, frames at `rate_hz`, default
    `ROAG_RATE_HZ`), one subject per participant, targets the recorded goals.

    Raises:
        RecordedDataError: not a zip archive, no participant file, a missing column, a cell that
            is not a number, a label that is not a goal number, a goal changing within a reach.
    """
    rate = check_rate(rate_hz, ROAG_RATE_HZ)
    found = [r for table in _tables(path) for r in _reaches(path, table)]
    # a reach with no hand frame has no path to predict or replay
    reaches = [r for r in found if np.isfinite(r.table.hand[r.rows]).all(axis=1).any()]
    keys = _goal_targets(reaches)
    trajs, goals_m, offsets = [], [np.zeros(3)] * len(keys), []
    for r in reaches:
        hand = r.table.hand[r.rows] * MM_TO_M
        finite = np.flatnonzero(np.all(np.isfinite(hand), axis=1))
        target, name = keys[_key(r.goal_mm)]
        goals_m[target] = r.goal_mm * MM_TO_M
        offsets.append(float(np.linalg.norm(hand[finite[-1]] - r.goal_mm * MM_TO_M)))
        trajs.append(_trajectory(r, hand, target, name, rate))
    meta = {
        "units_in_file": "mm",
        "rate_hz": rate,
        "rate_assumed": rate_hz is None,
        "hand_markers": sorted({r.table.marker for r in reaches}),
        "n_reaches_without_hand": len(found) - len(reaches),
        "median_end_to_goal_m": float(np.median(offsets)) if offsets else None,
    }
    ds = fitted_dataset(path, "roag", trajs, meta)
    layout_meta = {**ds.layout.meta, "goals_m": [g.tolist() for g in goals_m]}
    return ReachDataset(ds, dataclasses.replace(ds.layout, meta=layout_meta), ds.meta)


def _trajectory(
    r: _Reach, hand: np.ndarray, target: int, name: str, rate: float
) -> ReachTrajectory:
    meta = {
        "source": "dataset",
        "dataset": "roag",
        "file": r.table.member,
        "first_line": int(r.table.lines[r.rows.start]),
        "interval_label": r.label,
        "goal_m": (r.goal_mm * MM_TO_M).tolist(),
        "target_name": name,
        "rate_hz": rate,
        "t0_s": r.rows.start / rate,
        "clean": False,
    }
    t = np.arange(len(hand)) / rate
    return ReachTrajectory(
        t=t, hand=hand, target=target, subject=r.table.subject, layout="roag", meta=meta
    )


def _tables(path: Path) -> Iterator[_Table]:
    """Every participant file of the archive, in name order."""
    try:
        with zipfile.ZipFile(path) as zf:
            members = sorted(m for m in zf.namelist() if MEMBER.search(m))
            if not members:
                raise RecordedDataError(
                    path, "archive", "no participant file pNN_h_complete_data.csv in the archive"
                )
            subjects = [_subject(m) for m in members]
            twice = sorted({s for s in subjects if subjects.count(s) > 1})
            if twice:
                raise RecordedDataError(
                    path, "archive", f"more than one file for participant(s) {twice}: {members}"
                )
            for member, subject in zip(members, subjects, strict=True):
                with zf.open(member) as fh:
                    yield _read_table(path, member, subject, fh)
    except zipfile.BadZipFile as exc:
        raise RecordedDataError(path, "file", f"not a zip archive ({exc})") from exc


def _subject(member: str) -> str:
    """The participant of a member name matching `MEMBER` (``p7`` and ``p07`` are ``p07``)."""
    found = MEMBER.search(member)
    assert found is not None, member
    return f"p{int(found.group(1)):02d}"


def _read_table(path: Path, member: str, subject: str, fh: IO[bytes]) -> _Table:
    """One participant's CSV: the label, hand and goal columns of every non-blank row."""
    text = io.TextIOWrapper(fh, encoding="utf-8-sig", newline="")
    reader = csv.reader(text)
    try:
        header = [c.strip() for c in next(reader, [])]
        cols = {name: i for i, name in enumerate(header)}
        marker = next((m for m in HAND_MARKERS if {f"{m}_{a}" for a in "xyz"} <= set(cols)), None)
        names = ["interval_label", *_GOAL, *(f"{marker}_{a}" for a in "xyz")]
        missing = [n for n in names if n not in cols]
        if marker is None or missing:
            hand = " or ".join(f"{m}_x/y/z" for m in HAND_MARKERS)
            raise RecordedDataError(
                path, f"{member}, line 1", f"missing columns {missing or [hand]}; need "
                f"interval_label, goal_x/y/z and {hand}",
            )  # fmt: skip
        rows, lines = [], []
        for row in reader:
            if not row or all(not c.strip() for c in row):
                continue
            where = f"{member}, line {reader.line_num}"
            rows.append([_number(path, where, row, cols[n], n) for n in names])
            lines.append(reader.line_num)
    except UnicodeDecodeError as exc:
        raise RecordedDataError(path, member, f"not UTF-8 text ({exc})") from exc
    except csv.Error as exc:
        raise RecordedDataError(path, member, f"not valid CSV ({exc})") from exc
    a = np.array(rows, dtype=np.float64).reshape(-1, len(names))
    return _Table(subject, member, a[:, 0], a[:, 4:7], a[:, 1:4], np.array(lines), marker)


def _number(path: Path, where: str, row: list[str], i: int, name: str) -> float:
    cell = row[i].strip() if i < len(row) else ""
    if cell.lower() in ("", "nan"):
        return float("nan")
    try:
        return float(cell)
    except ValueError:
        raise RecordedDataError(
            path, f"{where}, column {name!r}", f"expected a number, got {cell!r}"
        ) from None


def _reaches(path: Path, table: _Table) -> list[_Reach]:
    """The runs of consecutive rows with one goal label, with their recorded goal."""
    labels = table.labels
    for k in np.flatnonzero(np.isfinite(labels) & (labels != 0)):
        if not (labels[k].is_integer() and labels[k] > 0):
            raise RecordedDataError(
                path, f"{table.member}, line {table.lines[k]}, column 'interval_label'",
                f"expected a goal number 1, 2, ... (0 or empty between reaches), got {labels[k]:g}",
            )  # fmt: skip
    lab = np.where(np.isfinite(labels), labels, 0.0)
    cuts = [0, *(np.flatnonzero(np.diff(lab) != 0) + 1).tolist(), len(lab)]
    out = []
    for a, b in itertools.pairwise(cuts):
        if lab[a] != 0:
            out.append(_Reach(table, int(lab[a]), slice(a, b), _goal(path, table, a, b)))
    return out


def _goal(path: Path, table: _Table, a: int, b: int) -> np.ndarray:
    """The recorded goal (mm) of rows a:b, checked constant within `GOAL_TOLERANCE_MM`."""
    goal = table.goal[a:b]
    ok = np.flatnonzero(np.all(np.isfinite(goal), axis=1))
    span = f"{table.member}, lines {table.lines[a]}-{table.lines[b - 1]}"
    if not ok.size:
        raise RecordedDataError(path, span, "a reach without a goal_x/y/z value")
    g = goal[ok[0]]
    worst = float(np.max(np.abs(goal[ok] - g)))
    if worst > GOAL_TOLERANCE_MM:
        raise RecordedDataError(
            path, span, f"goal_x/y/z changes by {worst:g} mm within one reach (interval_label "
            f"{table.labels[a]:g}); a reach has one goal",
        )  # fmt: skip
    return g


def _key(goal_mm: np.ndarray) -> tuple[int, ...]:
    return tuple(int(v) for v in np.round(goal_mm / GOAL_TOLERANCE_MM))


def _goal_targets(reaches: list[_Reach]) -> dict[tuple[int, ...], tuple[int, str]]:
    """Recorded goal -> (target index, name): goals ordered by the smallest label reaching
    them, named ``goal_<label>``."""
    first: dict[tuple[int, ...], int] = {}
    for r in reaches:
        k = _key(r.goal_mm)
        first[k] = min(first.get(k, r.label), r.label)
    order = sorted(first, key=lambda k: (first[k], k))
    return {k: (i, f"goal_{first[k]}") for i, k in enumerate(order)}
