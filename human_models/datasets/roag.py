"""Converter of ``roag`` (``all_participants_data.zip``) to a `ReachDataset`.

The archive holds one CSV per participant, ``pNN_h_complete_data.csv`` (a header row, then one
row per frame). The real files' columns: ``h_Elbow_*``, ``h_Sh_*``, ``h_Wrist_*`` (x, y, z,
mm), six joint angles, ``h_Wrist_Mid_*`` and ``interval_label`` (the goal 1-49 of the reach);
only ``p01`` adds the recorded goal ``goal_x/y/z``. Consecutive rows with one label are one reach
(in the real files one reach per goal and participant, back to back; a label of 0 or empty is
between reaches). Columns read: the hand marker ``h_Wrist_Mid_*`` (``h_Wrist_*`` where a file
has no mid-wrist marker), ``interval_label`` and, where present, ``goal_*``. Targets are the
labels (one target per goal number, across every participant); their positions are fitted at
the mean end points. The files state no sample rate: frames are taken at `ROAG_RATE_HZ`, an
assumption (``rate_hz=`` sets another).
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
#: A reach's recorded goal (where the file has one) may vary this much (mm).
GOAL_TOLERANCE_MM = 1.0
#: The hand marker columns' prefixes, in order of preference.
HAND_MARKERS: tuple[str, ...] = ("h_Wrist_Mid", "h_Wrist")
MEMBER = re.compile(r"(?:^|/)p(\d+)_h_complete_data\.csv$", re.IGNORECASE)
_GOAL = ("goal_x", "goal_y", "goal_z")


@dataclass(frozen=True)
class _Table:
    """One participant's frames: (N,) labels (NaN: empty), (N, 3) hand and goal in mm (goal
    all-NaN where the file has no goal columns), the (N,) line of each row, the hand marker."""

    subject: str
    member: str
    labels: np.ndarray
    hand: np.ndarray
    goal: np.ndarray
    lines: np.ndarray
    marker: str


@dataclass(frozen=True)
class _Reach:
    """A run of rows with one label; its recorded goal (mm) or None."""

    table: _Table
    label: int
    rows: slice
    goal_mm: np.ndarray | None


def convert(path: Path, rate_hz: float | None = None) -> ReachDataset:
    """The reaches of the verified archive `path` (mm -> m, frames at `rate_hz`, default
    `ROAG_RATE_HZ`), one subject per participant, one target per goal label.

    Raises:
        RecordedDataError: not a zip archive, no participant file, a missing column, a cell that
            is not a number, a label that is not a goal number, a goal changing within a reach.
    """
    rate = check_rate(rate_hz, ROAG_RATE_HZ)
    found = [r for table in _tables(path) for r in _reaches(path, table)]
    # a reach with no hand frame has no path to predict or replay
    reaches = [r for r in found if np.isfinite(r.table.hand[r.rows]).all(axis=1).any()]
    labels = sorted({r.label for r in reaches})
    target_of = {lab: k for k, lab in enumerate(labels)}
    trajs, offsets = [], []
    for r in reaches:
        hand = r.table.hand[r.rows] * MM_TO_M
        if r.goal_mm is not None:
            finite = np.flatnonzero(np.all(np.isfinite(hand), axis=1))
            offsets.append(float(np.linalg.norm(hand[finite[-1]] - r.goal_mm * MM_TO_M)))
        trajs.append(_trajectory(r, hand, target_of[r.label], rate))
    meta = {
        "units_in_file": "mm",
        "rate_hz": rate,
        "rate_assumed": rate_hz is None,
        "hand_markers": sorted({r.table.marker for r in reaches}),
        "n_reaches_without_hand": len(found) - len(reaches),
        "n_reaches_with_goal": len(offsets),
        "median_end_to_goal_m": float(np.median(offsets)) if offsets else None,
    }
    ds = fitted_dataset(path, "roag", trajs, meta)
    layout_meta = {**ds.layout.meta, "goals_m": _recorded_goals(reaches, labels)}
    return ReachDataset(ds, dataclasses.replace(ds.layout, meta=layout_meta), ds.meta)


def _recorded_goals(reaches: list[_Reach], labels: list[int]) -> list[list[float] | None]:
    """Per target (label order) the mean recorded goal (m) of its reaches that have one, else
    None (the files without goal columns)."""
    out: list[list[float] | None] = []
    for lab in labels:
        goals = [r.goal_mm for r in reaches if r.label == lab and r.goal_mm is not None]
        out.append((np.mean(goals, axis=0) * MM_TO_M).tolist() if goals else None)
    return out


def _trajectory(r: _Reach, hand: np.ndarray, target: int, rate: float) -> ReachTrajectory:
    meta = {
        "source": "dataset",
        "dataset": "roag",
        "file": r.table.member,
        "first_line": int(r.table.lines[r.rows.start]),
        "interval_label": r.label,
        "goal_m": None if r.goal_mm is None else (r.goal_mm * MM_TO_M).tolist(),
        "target_name": f"goal_{r.label}",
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


def _columns(path: Path, member: str, header: list[str]) -> tuple[str, list[str]]:
    """The hand marker and the columns to read (label, hand x/y/z, goal x/y/z if present)."""
    cols = set(header)
    marker = next((m for m in HAND_MARKERS if {f"{m}_{a}" for a in "xyz"} <= cols), None)
    if marker is None or "interval_label" not in cols:
        hand = " or ".join(f"{m}_x/y/z" for m in HAND_MARKERS)
        missing = [n for n in ("interval_label",) if n not in cols] or [hand]
        raise RecordedDataError(
            path,
            f"{member}, line 1",
            f"missing columns {missing}; need interval_label and {hand} (goal_x/y/z optional)",
        )
    goal = [n for n in _GOAL if n in cols]
    if goal and len(goal) != len(_GOAL):
        missing = [n for n in _GOAL if n not in cols]
        raise RecordedDataError(
            path, f"{member}, line 1", f"missing columns {missing}: goal_x/y/z go together"
        )
    return marker, ["interval_label", *(f"{marker}_{a}" for a in "xyz"), *goal]


def _read_table(path: Path, member: str, subject: str, fh: IO[bytes]) -> _Table:
    """One participant's CSV: the label, hand and (if present) goal columns of every non-blank
    row."""
    text = io.TextIOWrapper(fh, encoding="utf-8-sig", newline="")
    reader = csv.reader(text)
    try:
        header = [c.strip() for c in next(reader, [])]
        marker, names = _columns(path, member, header)
        cols = {name: i for i, name in enumerate(header)}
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
    goal = a[:, 4:7] if len(names) == 7 else np.full((len(a), 3), np.nan)
    return _Table(subject, member, a[:, 0], a[:, 1:4], goal, np.array(lines), marker)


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
                path,
                f"{table.member}, line {table.lines[k]}, column 'interval_label'",
                f"expected a goal number 1, 2, ... (0 or empty between reaches), got {labels[k]:g}",
            )
    lab = np.where(np.isfinite(labels), labels, 0.0)
    cuts = [0, *(np.flatnonzero(np.diff(lab) != 0) + 1).tolist(), len(lab)]
    out = []
    for a, b in itertools.pairwise(cuts):
        if lab[a] != 0:
            out.append(_Reach(table, int(lab[a]), slice(a, b), _goal(path, table, a, b)))
    return out


def _goal(path: Path, table: _Table, a: int, b: int) -> np.ndarray | None:
    """The recorded goal (mm) of rows a:b, checked constant within `GOAL_TOLERANCE_MM`; None
    where the rows have no goal value."""
    goal = table.goal[a:b]
    ok = np.flatnonzero(np.all(np.isfinite(goal), axis=1))
    if not ok.size:
        return None
    g = goal[ok[0]]
    worst = float(np.max(np.abs(goal[ok] - g)))
    if worst > GOAL_TOLERANCE_MM:
        span = f"{table.member}, lines {table.lines[a]}-{table.lines[b - 1]}"
        raise RecordedDataError(
            path,
            span,
            f"goal_x/y/z changes by {worst:g} mm within one reach (interval_label "
            f"{table.labels[a]:g}); a reach has one goal",
        )
    return g
