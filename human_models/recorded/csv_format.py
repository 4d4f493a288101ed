"""The CSV reader of recorded reaches (long format: one row per frame).

A header row is required. Columns (any order, names are case-sensitive, surrounding spaces ignored):

- ``trajectory`` — reach id (any non-empty string); rows are grouped by it, reaches keep the order
  of their first row. Rows of different reaches may interleave.
- ``t`` — time in seconds; strictly increasing within a reach, in file order.
- ``hand_x, hand_y, hand_z`` — hand position in ``units``; three empty cells (or ``nan``) mark a
  dropout frame (a NaN row). One empty cell of three is an error.
- ``target`` — constant within a reach: an integer index, or a target name of ``layout``. Without a
  layout, the distinct labels are mapped to indices in sorted order (numeric order if all are
  integers) and kept as target names (``target_<n>`` for integer labels).
- optional ``start`` — start index (integer; empty = -1, free start), constant within a reach.
- optional ``subject`` — subject id, constant within a reach (default: the ``subject=`` keyword,
  else ``"s0"``).
- optional joints — ``<joint>_x, <joint>_y, <joint>_z`` for all 13 `JOINT_NAMES` (all or none), in
  ``units``; three empty cells = that joint missing in that frame.
- optional arm angles — one column per `ARM_ANGLE_NAMES` entry (all six or none), radians (not
  scaled by ``units``); an empty cell is NaN.

Blank lines and lines starting with ``#`` are skipped (line numbers in errors are still the file's).
Other columns are an error unless listed in ``ignore_columns=``. Example::

    trajectory,t,hand_x,hand_y,hand_z,target,subject
    r1,0.0,0.18,-0.20,0.93,bin_2,alice
    r1,0.0083,0.181,-0.199,0.93,bin_2,alice
"""

from __future__ import annotations

import csv
import math
from collections.abc import Collection
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from human_models.data import ARM_ANGLE_NAMES, JOINT_NAMES, N_JOINTS
from human_models.errors import RecordedDataError
from human_models.recorded.raw import RawReach

CSV_REQUIRED: tuple[str, ...] = ("trajectory", "t", "hand_x", "hand_y", "hand_z", "target")
CSV_JOINT_COLUMNS: tuple[str, ...] = tuple(f"{j}_{a}" for j in JOINT_NAMES for a in "xyz")
CSV_OPTIONAL: tuple[str, ...] = ("start", "subject")
#: largest CSV file read, bytes (checked before it is opened)
MAX_CSV_BYTES = 64 << 20
#: most data rows read from one CSV file (the parsed rows take memory in proportion)
MAX_CSV_ROWS = 1_000_000


def read_csv(
    path: Path, scale: float, subject: str = "s0", ignore: Collection[str] = ()
) -> list[RawReach]:
    """The reaches of the CSV file `path`, positions times `scale` (metres per unit).

    Args:
        subject: subject of the reaches without a ``subject`` cell.
        ignore: extra columns to skip.

    Raises:
        RecordedDataError: a malformed file (names the line and column), one over
            `MAX_CSV_BYTES` or `MAX_CSV_ROWS`.
    """
    size = path.stat().st_size
    if size > MAX_CSV_BYTES:
        raise RecordedDataError(
            path,
            "file",
            f"{size} bytes, more than the {MAX_CSV_BYTES}-byte limit of a CSV "
            "recording; split it into files of fewer reaches, or convert it to .npz",
        )
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            reader = csv.reader(fh)
            header, hline = _read_header(path, reader)
            _check_header(path, header, hline, set(ignore))
            return _read_rows(_Columns(path, header, scale), reader, hline, subject)
    except UnicodeDecodeError as exc:
        raise RecordedDataError(path, "file", f"not UTF-8 text ({exc})") from exc
    except csv.Error as exc:
        raise RecordedDataError(path, "file", f"not valid CSV ({exc})") from exc


def _where(line: int, column: str | None = None) -> str:
    return f"line {line}" if column is None else f"line {line}, column {column!r}"


def _skip(row: list[str]) -> bool:
    return not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#")


def _read_header(path: Path, reader: Any) -> tuple[list[str], int]:
    """The header's stripped cells and its line number."""
    for row in reader:
        if not _skip(row):
            return [c.strip() for c in row], reader.line_num
    raise RecordedDataError(
        path,
        f"line {max(1, reader.line_num)}",
        f"empty file: expected a header row with the columns {','.join(CSV_REQUIRED)}",
    )


def _check_header(path: Path, header: list[str], hline: int, ignore: set[str]) -> None:
    seen: set[str] = set()
    for c in header:
        if c in seen:
            raise RecordedDataError(path, _where(hline, c), "duplicate column")
        seen.add(c)
    for c in CSV_REQUIRED:
        if c not in seen:
            raise RecordedDataError(
                path,
                _where(hline, c),
                f"missing column {c!r}; the header must have {','.join(CSV_REQUIRED)}",
            )
    for group, cols in (("joint", CSV_JOINT_COLUMNS), ("arm angle", ARM_ANGLE_NAMES)):
        present = seen & set(cols)
        if present and present != set(cols):
            missing = [c for c in cols if c not in present]
            raise RecordedDataError(
                path,
                _where(hline, missing[0]),
                f"wrong {group} column set: {len(present)} of {len(cols)} given, missing "
                f"{missing[:8]}{' ...' if len(missing) > 8 else ''}; give all of them or none",
            )
    allowed = set(CSV_REQUIRED) | set(CSV_OPTIONAL) | set(CSV_JOINT_COLUMNS) | set(ARM_ANGLE_NAMES)
    for c in header:
        if c not in allowed and c not in ignore:
            raise RecordedDataError(
                path,
                _where(hline, c),
                f"unknown column; expected {','.join(CSV_REQUIRED)} plus optional start, "
                "subject, <joint>_x/_y/_z for the 13 JOINT_NAMES and the ARM_ANGLE_NAMES "
                "(or pass ignore_columns=[...])",
            )


@dataclass(frozen=True)
class _Key:
    """The per-reach cells of one data row."""

    rid: str
    t: float
    target: str
    start: int
    subject: str


class _Columns:
    """Reads the cells of data rows under a checked header (positions times `scale`)."""

    def __init__(self, path: Path, header: list[str], scale: float) -> None:
        self.path, self.header, self.scale = path, header, scale
        self.col = {c: i for i, c in enumerate(header)}
        self.has_joints = "neck_x" in self.col
        self.has_angles = ARM_ANGLE_NAMES[0] in self.col
        self.hand_idx = [self.col[f"hand_{a}"] for a in "xyz"]
        self.joint_idx = (
            [[self.col[f"{j}_{a}"] for a in "xyz"] for j in JOINT_NAMES] if self.has_joints else []
        )
        self.angle_idx = [self.col[a] for a in ARM_ANGLE_NAMES] if self.has_angles else []

    def error(self, line: int, column: str | None, problem: str) -> RecordedDataError:
        return RecordedDataError(self.path, _where(line, column), problem)

    def num(self, row: list[str], i: int, line: int) -> float:
        cell = row[i].strip()
        try:
            v = float(cell)
        except ValueError:
            raise self.error(line, self.header[i], f"expected a number, got {cell!r}") from None
        if math.isinf(v):
            raise self.error(line, self.header[i], f"expected a finite number, got {cell!r}")
        return v

    def point(self, row: list[str], idx: list[int], line: int) -> list[float]:
        """Three cells in metres; three empty ones are a NaN point."""
        empty = [not row[i].strip() or row[i].strip().lower() == "nan" for i in idx]
        if all(empty):
            return [math.nan] * 3
        if any(empty):
            raise self.error(
                line,
                self.header[idx[empty.index(True)]],
                "empty cell in a partly given point: a missing point leaves all three of "
                f"{[self.header[j] for j in idx]} empty",
            )
        return [self.num(row, i, line) * self.scale for i in idx]

    def key(self, row: list[str], line: int, default_subject: str) -> _Key:
        """The reach id, time, target, start and subject cells of a data row, checked."""
        if len(row) != len(self.header):
            raise self.error(
                line, None, f"{len(row)} fields, expected {len(self.header)} (one per column)"
            )
        col = self.col
        rid = row[col["trajectory"]].strip()
        if not rid:
            raise self.error(line, "trajectory", "empty trajectory id")
        t_cell = row[col["t"]].strip()
        if not t_cell or t_cell.lower() == "nan":
            raise self.error(line, "t", "expected a time in seconds")
        t = self.num(row, col["t"], line)
        target = row[col["target"]].strip()
        if not target:
            raise self.error(line, "target", "empty target: expected an index or a name")
        subject = default_subject
        if "subject" in col and row[col["subject"]].strip():
            subject = row[col["subject"]].strip()
        return _Key(rid, t, target, self.start(row, line), subject)

    def start(self, row: list[str], line: int) -> int:
        if "start" not in self.col or not row[self.col["start"]].strip():
            return -1
        cell = row[self.col["start"]].strip()
        try:
            start = int(cell)
        except ValueError:
            raise self.error(
                line, "start", f"expected an integer start index, got {cell!r}"
            ) from None
        if start < -1:
            raise self.error(line, "start", f"start must be >= -1, got {start}")
        return start

    def values(self, row: list[str], line: int) -> tuple[list[float], list[float], list[float]]:
        """Hand (3), joints (39, or empty) and arm angles (6, or empty) of a data row."""
        hand = self.point(row, self.hand_idx, line)
        joints = [v for idx in self.joint_idx for v in self.point(row, idx, line)]
        angles = [
            math.nan if not row[i].strip() else self.num(row, i, line)  # radians, not scaled
            for i in self.angle_idx
        ]
        return hand, joints, angles


@dataclass
class _Frames:
    """A reach being read: its labels and the frames so far."""

    key: _Key
    where: str
    t: list[float] = field(default_factory=list)
    hand: list[list[float]] = field(default_factory=list)
    joints: list[list[float]] = field(default_factory=list)
    angles: list[list[float]] = field(default_factory=list)
    last_line: int = 0

    def check_next(self, cols: _Columns, line: int, key: _Key) -> None:
        """`key` continues this reach: same labels, later time."""
        for c in ("target", "start", "subject"):
            old, new = getattr(self.key, c), getattr(key, c)
            if old != new:
                raise cols.error(
                    line,
                    c,
                    f"{c} {new!r} differs from {old!r} earlier in trajectory {key.rid!r}; "
                    f"{c} must be constant within a trajectory",
                )
        if not key.t > self.t[-1]:
            raise cols.error(
                line,
                "t",
                f"t = {key.t!r} s is not greater than {self.t[-1]!r} s on line {self.last_line} "
                f"(trajectory {key.rid!r}): t must increase strictly within a trajectory",
            )

    def to_raw(self, has_joints: bool, has_angles: bool) -> RawReach:
        n, k = len(self.t), self.key
        return RawReach(
            k.rid,
            self.where,
            k.target,
            k.start,
            k.subject,
            np.array(self.t),
            np.array(self.hand).reshape(n, 3),
            np.array(self.joints).reshape(n, N_JOINTS, 3) if has_joints else None,
            np.array(self.angles).reshape(n, 6) if has_angles else None,
        )


def _read_rows(cols: _Columns, reader: Any, hline: int, default_subject: str) -> list[RawReach]:
    reaches: dict[str, _Frames] = {}
    line = hline
    n_rows = 0
    for row in reader:
        line = reader.line_num
        if _skip(row):
            continue
        n_rows += 1
        if n_rows > MAX_CSV_ROWS:
            raise RecordedDataError(
                cols.path, _where(line), f"more than {MAX_CSV_ROWS} data rows; split the file"
            )
        key = cols.key(row, line, default_subject)
        r = reaches.get(key.rid)
        if r is None:
            r = reaches[key.rid] = _Frames(key, _where(line, "target"))
        else:
            r.check_next(cols, line, key)
        hand, joints, angles = cols.values(row, line)
        r.t.append(key.t)
        r.hand.append(hand)
        if cols.has_joints:
            r.joints.append(joints)
        if cols.has_angles:
            r.angles.append(angles)
        r.last_line = line
    if not reaches:
        raise RecordedDataError(cols.path, _where(line), "no data rows after the header")
    return [r.to_raw(cols.has_joints, cols.has_angles) for r in reaches.values()]
