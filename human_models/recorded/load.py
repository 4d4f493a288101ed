"""Load recorded reaches (CSV, the package's ``.npz``, C3D motion capture) and fit a layout to them.

`load_recorded` reads a file into a `ReachDataset`. With ``layout=`` the reaches are checked against
that layout; without one, `fit_layout` builds one from the data (targets at the mean end points).
Positions are converted to metres (``units``); times are seconds; each reach's ``t`` starts at 0
(the file's time of its first frame is kept in ``meta['t0_s']``).

CSV format (long: one row per frame)
------------------------------------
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

C3D (needs ``pip install reach-envs[mocap]``, read with ezc3d)
-------------------------------------------------------------
``marker_map`` maps marker labels (``POINT:LABELS``) to ``"hand"`` (required, exactly one) and
optionally to all 13 `JOINT_NAMES`. Units come from ``POINT:UNITS`` (``units`` is used only when the
file has none); the rate from ``POINT:RATE`` (``rate_hz=`` overrides it). Invalid points (residual
< 0) are NaN. Reaches are cut, in this order of precedence, by:

- ``segments=[(t_start_s, t_end_s, target), ...]`` — times in seconds on the file's clock
  (frame ``f`` of the capture at ``f / rate``), both ends inclusive;
- ``target=<name or index>`` — the whole recording is one reach;
- C3D events: an event labelled ``start:<target>`` opens a reach at its frame; it ends at the frame
  of the next ``end`` event, else just before the next ``start:`` event, else at the last frame.
  Events whose context is neither empty, ``General`` nor the ``hand_side`` (``Right``/``Left``) and
  events with other labels are ignored.

``start=`` (default -1) and ``subject=`` (default ``SUBJECTS:NAMES``, else the file's stem) apply to
every reach of the file.

Errors
------
A malformed file raises `RecordedDataError` naming the file, the line (CSV, 1-based) or the field,
and what was expected; nothing is half-returned. Unknown ``units``/``format`` raise `ValueError`.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from human_models.data import ARM_ANGLE_NAMES, JOINT_NAMES, N_JOINTS, ReachDataset, ReachTrajectory
from human_models.errors import RecordedDataError
from human_models.layouts import Layout, clear_goals, get_layout

Units = Literal["m", "cm", "mm"]
UNITS: tuple[str, ...] = ("m", "cm", "mm")
_SCALE = {"m": 1.0, "cm": 0.01, "mm": 0.001}
Format = Literal["auto", "csv", "npz", "c3d"]
FORMATS: tuple[str, ...] = ("auto", "csv", "npz", "c3d")
_SUFFIX_FORMAT = {".csv": "csv", ".npz": "npz", ".c3d": "c3d"}

CSV_REQUIRED: tuple[str, ...] = ("trajectory", "t", "hand_x", "hand_y", "hand_z", "target")
CSV_JOINT_COLUMNS: tuple[str, ...] = tuple(f"{j}_{a}" for j in JOINT_NAMES for a in "xyz")
CSV_OPTIONAL: tuple[str, ...] = ("start", "subject")

#: Fitted-layout geometry (metres): the table top sits this far below the lowest target, the
#: workspace box extends this far beyond the data, the robot base this far beyond the targets.
_TABLE_BELOW_TARGETS_M = 0.02
_WORKSPACE_MARGIN_M = 0.05
_ROBOT_BEYOND_M = 0.40
_BASE_BEHIND_M, _BASE_SIDE_M = 0.23, 0.17  # shoulder midpoint vs hand start, as in sort_bins
_GOAL_LIFT_M = 0.25  # same lift as the built-in bins layouts
_SHOULDER_L, _SHOULDER_R = JOINT_NAMES.index("shoulder_l"), JOINT_NAMES.index("shoulder_r")


@dataclass
class _Reach:
    """A reach being parsed (lists grow row by row)."""

    rid: str
    where: str  # where its target label was read, for errors
    target: str
    start: int
    subject: str
    t: list[float] = field(default_factory=list)
    hand: list[list[float]] = field(default_factory=list)
    joints: list[list[float]] = field(default_factory=list)
    angles: list[list[float]] = field(default_factory=list)
    last_line: int = 0
    arrays: dict[str, np.ndarray | None] = field(default_factory=dict)


def _check_choice(value: Any, allowed: tuple[str, ...], what: str) -> None:
    if value not in allowed:
        raise ValueError(f"unknown {what} {value!r}; expected one of {allowed}")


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
    """Read recorded reaches from a CSV, ``.npz`` or C3D file (formats: module docstring).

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
    fmt = format
    if fmt == "auto":
        fmt = _SUFFIX_FORMAT.get(path.suffix.lower(), "")
        if not fmt:
            raise ValueError(
                f"cannot tell the format of {str(path)!r} from its suffix {path.suffix!r}; "
                f"pass format= one of {FORMATS[1:]}"
            )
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
        reaches = _read_csv(path, _SCALE[units], kw)
    else:
        _check_kw(kw, ("target", "segments", "start", "subject"), "c3d")
        reaches, rate_hz = _read_c3d(path, _SCALE[units], marker_map, rate_hz, hand_side, kw)
    return _build(path, fmt, units, reaches, layout, rate_hz, hand_side, name)


def _check_kw(kw: Mapping[str, Any], allowed: tuple[str, ...], fmt: str) -> None:
    unknown = sorted(set(kw) - set(allowed))
    if unknown:
        raise TypeError(
            f"unexpected keyword(s) {unknown} for format {fmt!r}; allowed: {list(allowed)}"
        )


# -- npz -------------------------------------------------------------------------------------------


def _load_npz(path: Path, layout: Layout | None) -> ReachDataset:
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


# -- CSV -------------------------------------------------------------------------------------------


def _where(line: int, column: str | None = None) -> str:
    return f"line {line}" if column is None else f"line {line}, column {column!r}"


def _read_csv(path: Path, scale: float, kw: Mapping[str, Any]) -> list[_Reach]:
    default_subject = str(kw.get("subject", "s0"))
    ignore = set(kw.get("ignore_columns", ()))
    try:
        with open(path, encoding="utf-8-sig", newline="") as fh:
            return _parse_csv(path, csv.reader(fh), scale, default_subject, ignore)
    except UnicodeDecodeError as exc:
        raise RecordedDataError(path, "file", f"not UTF-8 text ({exc})") from exc
    except csv.Error as exc:
        raise RecordedDataError(path, "file", f"not valid CSV ({exc})") from exc


def _skip(row: list[str]) -> bool:
    return not row or all(not c.strip() for c in row) or row[0].lstrip().startswith("#")


def _parse_csv(
    path: Path, reader: Any, scale: float, default_subject: str, ignore: set[str]
) -> list[_Reach]:
    header: list[str] | None = None
    hline = 0
    for row in reader:
        if not _skip(row):
            header, hline = [c.strip() for c in row], reader.line_num
            break
    if header is None:
        raise RecordedDataError(
            path,
            f"line {max(1, reader.line_num)}",
            f"empty file: expected a header row with the columns {','.join(CSV_REQUIRED)}",
        )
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
    col = {c: i for i, c in enumerate(header)}
    has_joints = "neck_x" in col
    has_angles = ARM_ANGLE_NAMES[0] in col
    hand_idx = [col[f"hand_{a}"] for a in "xyz"]
    joint_idx = [[col[f"{j}_{a}"] for a in "xyz"] for j in JOINT_NAMES] if has_joints else []
    angle_idx = [col[a] for a in ARM_ANGLE_NAMES] if has_angles else []

    def num(row: list[str], i: int, line: int) -> float:
        cell = row[i].strip()
        try:
            v = float(cell)
        except ValueError:
            raise RecordedDataError(
                path, _where(line, header[i]), f"expected a number, got {cell!r}"
            ) from None
        if math.isinf(v):
            raise RecordedDataError(
                path, _where(line, header[i]), f"expected a finite number, got {cell!r}"
            )
        return v

    def point(row: list[str], idx: list[int], line: int) -> list[float]:
        empty = [not row[i].strip() or row[i].strip().lower() == "nan" for i in idx]
        if all(empty):
            return [math.nan] * 3
        if any(empty):
            i = idx[empty.index(True)]
            raise RecordedDataError(
                path,
                _where(line, header[i]),
                "empty cell in a partly given point: a missing point leaves all three of "
                f"{[header[j] for j in idx]} empty",
            )
        return [num(row, i, line) * scale for i in idx]

    reaches: dict[str, _Reach] = {}
    line = hline
    for row in reader:
        line = reader.line_num
        if _skip(row):
            continue
        if len(row) != len(header):
            raise RecordedDataError(
                path, _where(line), f"{len(row)} fields, expected {len(header)} (one per column)"
            )
        rid = row[col["trajectory"]].strip()
        if not rid:
            raise RecordedDataError(path, _where(line, "trajectory"), "empty trajectory id")
        t_cell = row[col["t"]].strip()
        if not t_cell or t_cell.lower() == "nan":
            raise RecordedDataError(path, _where(line, "t"), "expected a time in seconds")
        t = num(row, col["t"], line)
        target = row[col["target"]].strip()
        if not target:
            raise RecordedDataError(
                path, _where(line, "target"), "empty target: expected an index or a name"
            )
        start = -1
        if "start" in col and row[col["start"]].strip():
            cell = row[col["start"]].strip()
            try:
                start = int(cell)
            except ValueError:
                raise RecordedDataError(
                    path, _where(line, "start"), f"expected an integer start index, got {cell!r}"
                ) from None
            if start < -1:
                raise RecordedDataError(
                    path, _where(line, "start"), f"start must be >= -1, got {start}"
                )
        subject = default_subject
        if "subject" in col and row[col["subject"]].strip():
            subject = row[col["subject"]].strip()
        r = reaches.get(rid)
        if r is None:
            r = reaches[rid] = _Reach(rid, _where(line, "target"), target, start, subject)
        else:
            for c, old, new in (
                ("target", r.target, target),
                ("start", r.start, start),
                ("subject", r.subject, subject),
            ):
                if old != new:
                    raise RecordedDataError(
                        path,
                        _where(line, c),
                        f"{c} {new!r} differs from {old!r} earlier in trajectory {rid!r}; "
                        f"{c} must be constant within a trajectory",
                    )
            if not t > r.t[-1]:
                raise RecordedDataError(
                    path,
                    _where(line, "t"),
                    f"t = {t!r} s is not greater than {r.t[-1]!r} s on line {r.last_line} "
                    f"(trajectory {rid!r}): t must increase strictly within a trajectory",
                )
        r.t.append(t)
        r.hand.append(point(row, hand_idx, line))
        if has_joints:
            r.joints.append([v for idx in joint_idx for v in point(row, idx, line)])
        if has_angles:
            r.angles.append(
                [
                    math.nan if not row[i].strip() else num(row, i, line)  # radians, not scaled
                    for i in angle_idx
                ]
            )
        r.last_line = line
    if not reaches:
        raise RecordedDataError(path, _where(line), "no data rows after the header")
    out = list(reaches.values())
    for r in out:
        n = len(r.t)
        r.arrays = {
            "t": np.array(r.t),
            "hand": np.array(r.hand).reshape(n, 3),
            "joints": np.array(r.joints).reshape(n, N_JOINTS, 3) if has_joints else None,
            "arm_angles": np.array(r.angles).reshape(n, 6) if has_angles else None,
        }
    return out


# -- C3D -------------------------------------------------------------------------------------------


def _import_ezc3d() -> Any:
    try:
        import ezc3d  # optional dependency (extra "mocap"), imported lazily
    except ImportError as exc:
        raise ImportError(
            "reading C3D files needs ezc3d: pip install 'reach-envs[mocap]' (or pip install ezc3d)"
        ) from exc
    return ezc3d


def _param(params: Any, group: str, name: str) -> Any:
    try:
        return params[group][name]["value"]
    except (KeyError, TypeError):
        return None


def _read_c3d(
    path: Path,
    scale_default: float,
    marker_map: Mapping[str, str] | None,
    rate_hz: float | None,
    hand_side: str,
    kw: Mapping[str, Any],
) -> tuple[list[_Reach], float]:
    ezc3d = _import_ezc3d()
    if not marker_map:
        raise ValueError(
            "marker_map is required for C3D: map a marker label to 'hand' (and optionally labels "
            "to all 13 JOINT_NAMES), e.g. marker_map={'RFIN': 'hand'}"
        )
    roles = list(marker_map.values())
    valid = ("hand", *JOINT_NAMES)
    for m, role in marker_map.items():
        if role not in valid:
            raise ValueError(
                f"marker_map[{m!r}] = {role!r}; expected 'hand' or one of {JOINT_NAMES}"
            )
    if roles.count("hand") != 1:
        raise ValueError(
            f"marker_map must map exactly one marker to 'hand', got {roles.count('hand')}"
        )
    jroles = [r for r in roles if r != "hand"]
    if len(set(jroles)) != len(jroles):
        raise ValueError("marker_map maps two markers to the same joint")
    if jroles and set(jroles) != set(JOINT_NAMES):
        missing = [j for j in JOINT_NAMES if j not in jroles]
        raise ValueError(f"marker_map gives some joints but not {missing}; give all 13 or none")
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises RuntimeError/IOError on bad files
        raise RecordedDataError(path, "file", f"not a readable C3D file ({exc})") from exc
    params = c["parameters"]
    labels = [str(s).strip() for s in (_param(params, "POINT", "LABELS") or [])]
    index: dict[str, int] = {}
    for m, role in marker_map.items():
        if m not in labels:
            raise RecordedDataError(
                path,
                "POINT:LABELS",
                f"marker {m!r} (for {role!r}) not in the file; it has {labels}",
            )
        index[role] = labels.index(m)
    rate_v = _param(params, "POINT", "RATE")
    rate = float(rate_hz) if rate_hz else float(np.ravel(rate_v)[0]) if rate_v is not None else 0.0
    if not rate > 0:
        raise RecordedDataError(path, "POINT:RATE", f"expected a rate > 0 Hz, got {rate_v!r}")
    unit_v = _param(params, "POINT", "UNITS")
    unit = str(unit_v[0]).strip().lower() if unit_v is not None and len(unit_v) else ""
    if unit and unit not in _SCALE:
        raise RecordedDataError(path, "POINT:UNITS", f"unknown units {unit!r}; expected {UNITS}")
    scale = _SCALE[unit] if unit else scale_default
    pts = np.array(c["data"]["points"], dtype=np.float64)  # (4, markers, frames)
    n = pts.shape[2] if pts.ndim == 3 else 0
    if n == 0:
        raise RecordedDataError(path, "data.points", "no frames in the file")
    try:
        res = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)
        pts[:3][np.broadcast_to(res < 0, pts[:3].shape)] = np.nan
    except (KeyError, TypeError, ValueError):
        pass
    xyz = pts[:3].transpose(2, 1, 0) * scale  # (frames, markers, 3) in metres
    hand = xyz[:, index["hand"]]
    joints = xyz[:, [index[j] for j in JOINT_NAMES]] if jroles else None
    first = int(c["header"]["points"]["first_frame"])

    def frame(time_s: float, where: str) -> int:
        f = round(float(time_s) * rate) - first
        if not 0 <= f < n:
            raise RecordedDataError(
                path,
                where,
                f"time {time_s!r} s is outside the recording ({first / rate:g} to "
                f"{(first + n - 1) / rate:g} s)",
            )
        return f

    segs: list[tuple[int, int, str, str]] = []
    if "segments" in kw:
        for i, seg in enumerate(kw["segments"]):
            try:
                t0, t1, target = seg
            except (TypeError, ValueError):
                raise ValueError(
                    f"segments[{i}] = {seg!r}; expected (t_start_s, t_end_s, target)"
                ) from None
            w = f"segments[{i}]"
            segs.append((frame(t0, w), frame(t1, w), str(target), w))
    elif "target" in kw:
        segs.append((0, n - 1, str(kw["target"]), "target="))
    else:
        ev_labels = [str(s).strip() for s in (_param(params, "EVENT", "LABELS") or [])]
        ev_times = _param(params, "EVENT", "TIMES")
        ev_ctx = list(_param(params, "EVENT", "CONTEXTS") or [""] * len(ev_labels))
        events = []
        if ev_labels:
            tt = np.asarray(ev_times, dtype=np.float64).reshape(2, -1)
            ctx_ok = ("", "general", hand_side)
            for i, lab in enumerate(ev_labels):
                if str(ev_ctx[i]).strip().lower() in ctx_ok:
                    events.append((60.0 * tt[0, i] + tt[1, i], i, lab))
        events.sort()
        open_: tuple[int, str, str] | None = None
        for time_s, i, lab in events:
            w = f"EVENT {i} ({lab!r} at {time_s:g} s)"
            if lab.startswith("start:"):
                f = frame(time_s, w)
                if open_ is not None:
                    segs.append((open_[0], f - 1, open_[1], open_[2]))
                target = lab[len("start:") :].strip()
                if not target:
                    raise RecordedDataError(path, w, "expected 'start:<target name or index>'")
                open_ = (f, target, w)
            elif lab == "end":
                if open_ is None:
                    raise RecordedDataError(path, w, "an 'end' event with no open reach")
                segs.append((open_[0], frame(time_s, w), open_[1], open_[2]))
                open_ = None
        if open_ is not None:
            segs.append((open_[0], n - 1, open_[1], open_[2]))
        if not segs:
            raise RecordedDataError(
                path,
                "EVENT:LABELS",
                "no reach found: mark each reach with an event 'start:<target>' (optionally "
                "closed by 'end'), or pass target= or segments=",
            )
    subj = _param(params, "SUBJECTS", "NAMES")
    subject = str(kw.get("subject") or (subj[0] if subj is not None and len(subj) else "") or "")
    subject = subject.strip() or path.stem
    start = int(kw.get("start", -1))
    times = (first + np.arange(n)) / rate
    out = []
    for k, (a, b, target, w) in enumerate(segs):
        if b < a:
            raise RecordedDataError(path, w, f"reach ends (frame {b}) before it starts ({a})")
        r = _Reach(f"{path.stem}:{k}", w, target, start, subject)
        r.arrays = {
            "t": times[a : b + 1],
            "hand": hand[a : b + 1],
            "joints": None if joints is None else joints[a : b + 1],
            "arm_angles": None,
        }
        out.append(r)
    return out, rate


# -- shared: labels, trajectories, layout ------------------------------------------------------


def _as_int(s: str) -> int | None:
    try:
        return int(s)
    except ValueError:
        return None


def _names_hint(names: Sequence[str]) -> str:
    return str(list(names)) if len(names) <= 12 else f"{list(names[:10])} ... ({len(names)} names)"


def _resolve_targets(
    path: Path, reaches: list[_Reach], layout: Layout | None
) -> tuple[list[int], list[str]]:
    if layout is not None:
        k = layout.n_targets
        idx: list[int] = []
        for r in reaches:
            if r.target in layout.target_names:
                idx.append(layout.target_names.index(r.target))
                continue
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
                    f"target {v} out of range for layout {layout.name!r} with {k} targets "
                    f"(0..{k - 1})",
                )
            idx.append(v)
        return idx, [layout.target_names[i] for i in idx]
    labels = sorted({r.target for r in reaches})
    ints = [_as_int(s) for s in labels]
    if all(v is not None for v in ints):
        order = sorted(labels, key=int)
        names = {s: f"target_{int(s)}" for s in order}
    else:
        order, names = labels, {s: s for s in labels}
    pos = {s: i for i, s in enumerate(order)}
    return [pos[r.target] for r in reaches], [names[r.target] for r in reaches]


def _build(
    path: Path,
    fmt: str,
    units: str,
    reaches: list[_Reach],
    layout: Layout | None,
    rate_hz: float | None,
    hand_side: str,
    name: str | None,
) -> ReachDataset:
    targets, tnames = _resolve_targets(path, reaches, layout)
    starts = [r.start for r in reaches]
    if layout is not None:
        for r in reaches:
            if r.start >= layout.n_starts:
                raise RecordedDataError(
                    path,
                    r.where.replace("'target'", "'start'"),
                    f"start {r.start} out of range for layout {layout.name!r} with "
                    f"{layout.n_starts} starts (0..{layout.n_starts - 1}, or -1 for free)",
                )
    else:  # distinct start labels -> 0..S-1 in sorted order, -1 stays free
        pos = {s: i for i, s in enumerate(sorted({s for s in starts if s >= 0}))}
        starts = [pos.get(s, -1) for s in starts]
    if rate_hz is None:
        dts = np.concatenate([np.diff(r.arrays["t"]) for r in reaches])
        if dts.size == 0:
            raise RecordedDataError(
                path, "t", "cannot infer the rate from one-frame trajectories; pass rate_hz="
            )
        rate_hz = float(1.0 / np.median(dts))
    layout_name = layout.name if layout is not None else (name or "recorded")
    trajs = []
    for r, k, tname, s in zip(reaches, targets, tnames, starts, strict=True):
        a = r.arrays
        t0 = float(a["t"][0])  # type: ignore[index]
        meta = {
            "source": "recorded",
            "file": path.name,
            "trajectory_id": r.rid,
            "rate_hz": float(rate_hz),
            "t0_s": t0,
            "target_name": tname,
            "clean": False,
        }
        try:
            trajs.append(
                ReachTrajectory(
                    t=a["t"] - t0,  # type: ignore[operator]
                    hand=a["hand"],  # type: ignore[arg-type]
                    joints=a["joints"],
                    arm_angles=a["arm_angles"],
                    target=k,
                    start=s,
                    subject=r.subject,
                    layout=layout_name,
                    meta=meta,
                )
            )
        except ValueError as exc:
            raise RecordedDataError(path, f"trajectory {r.rid!r}", str(exc)) from exc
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


def _first_last(tr: ReachTrajectory) -> tuple[np.ndarray, np.ndarray] | None:
    ok = np.flatnonzero(np.all(np.isfinite(tr.hand), axis=1))
    return None if ok.size == 0 else (tr.hand[ok[0]], tr.hand[ok[-1]])


def fit_layout(
    trajectories: Sequence[ReachTrajectory],
    *,
    name: str = "recorded",
    base: Layout | None = None,
    hand_side: Literal["right", "left"] = "right",
) -> Layout:
    """A ``bins`` layout fitted to recorded reaches (metres, world frame z-up).

    - targets: mean last finite hand point of the reaches of each target label (0..K-1, every
      label needs a reach); names from ``meta['target_name']`` when consistent, else
      ``target_<k>``; radius: twice the RMS spread of the end points, clipped to [2, 10] cm and to
      half the distance to the nearest other target.
    - starts: mean first finite hand point per start label; without start labels (all -1) one
      start at the mean first point, ``free_start=True``, radius the RMS spread (>= 3 cm).
    - table top 2 cm below the lowest target; the person stands (table >= 0.8 m) or sits behind
      the starts, away from the targets and towards the body's middle (or under the shoulder
      midpoint at the first frame when joints are given);
      the robot base 40 cm beyond the farthest target, facing the person; robot goals the
      farthest-target work place 25 cm up (as `human_models.layouts` does for bins); workspace the
      data's bounding box plus 5 cm; rate the median of the reaches' rates.

    With `base`, its targets and starts are replaced where the data has reaches (the rest are kept)
    and its other fields (kind, names, posture, table, robot base...) are kept; the workspace grows
    to hold the data; robot goals are recomputed for kind ``bins``.

    Raises:
        ValueError: no usable reach, fewer than 2 targets, or a target label without reaches.
    """
    trajs = list(trajectories)
    pts = [_first_last(tr) for tr in trajs]
    used = [i for i, p in enumerate(pts) if p is not None]
    if not used:
        raise ValueError("no trajectory has a finite hand frame")
    labels = np.array([trajs[i].target for i in used])
    firsts = np.array([pts[i][0] for i in used])  # type: ignore[index]
    ends = np.array([pts[i][1] for i in used])  # type: ignore[index]
    if labels.min() < 0:
        raise ValueError(f"negative target index {int(labels.min())}")
    k = base.n_targets if base is not None else int(labels.max()) + 1
    if base is None and k < 2:
        raise ValueError("reaches to at least 2 targets are needed to fit a layout")
    if labels.max() >= k:
        raise ValueError(
            f"target {int(labels.max())} out of range for base layout with {k} targets"
        )
    targets = np.array(base.targets) if base is not None else np.zeros((k, 3))
    spread = np.full(k, np.nan)
    for j in range(k):
        sel = labels == j
        if not sel.any():
            if base is None:
                raise ValueError(
                    f"no reach to target {j}: target labels must be 0..K-1 with reaches to each "
                    f"(got {sorted(set(labels.tolist()))})"
                )
            continue
        targets[j] = ends[sel].mean(axis=0)
        spread[j] = math.sqrt(np.mean(np.sum((ends[sel, :2] - targets[j, :2]) ** 2, axis=1)))
    d = np.linalg.norm(targets[:, None, :2] - targets[None, :, :2], axis=-1)
    np.fill_diagonal(d, np.inf)
    radius = np.clip(2.0 * np.nan_to_num(spread, nan=0.015), 0.02, 0.10)
    radius = np.minimum(radius, 0.5 * d.min(axis=1))
    if base is not None:
        radius = np.where(np.isnan(spread), base.target_radius_m, radius)

    names = []
    for j in range(k):
        got = {trajs[i].meta.get("target_name") for i in used if trajs[i].target == j}
        if base is not None:
            names.append(base.target_names[j])
        elif len(got) == 1 and isinstance(next(iter(got)), str):
            names.append(str(next(iter(got))))
        else:
            names.append(f"target_{j}")
    if len(set(names)) != k:
        names = [f"target_{j}" for j in range(k)]

    slabels = np.array([trajs[i].start for i in used])
    free = bool(np.all(slabels < 0))
    if free:
        starts = firsts.mean(axis=0, keepdims=True)
        start_radius = max(
            0.03, math.sqrt(np.mean(np.sum((firsts[:, :2] - starts[0, :2]) ** 2, axis=1)))
        )
        start_groups = [np.ones(len(used), dtype=bool)]
    else:
        n_s = int(slabels.max()) + 1
        if base is not None and base.n_starts >= n_s:
            n_s = base.n_starts
        starts = np.zeros((n_s, 3))
        start_groups = []
        rms = [0.0]
        for s in range(n_s):
            sel = slabels == s
            start_groups.append(sel)
            if sel.any():
                starts[s] = firsts[sel].mean(axis=0)
                rms.append(
                    math.sqrt(np.mean(np.sum((firsts[sel, :2] - starts[s, :2]) ** 2, axis=1)))
                )
            elif base is not None and s < base.n_starts:
                starts[s] = base.starts[s]
            else:
                raise ValueError(f"no reach from start {s}: start labels must be 0..S-1 or -1")
        start_radius = max(0.03, max(rms))

    table_z = float(targets[:, 2].min() - _TABLE_BELOW_TARGETS_M)
    centre = targets[:, :2].mean(axis=0)
    toward = centre - starts[:, :2].mean(axis=0)
    norm = float(np.linalg.norm(toward))
    u = toward / norm if norm > 1e-9 else np.array([1.0, 0.0])
    bases = np.zeros((len(starts), 3))
    for s, sel in enumerate(start_groups):
        shoulders = []
        for i in np.flatnonzero(sel):
            j = trajs[used[i]].joints
            if j is not None:
                mid = 0.5 * (j[:, _SHOULDER_L] + j[:, _SHOULDER_R])
                ok = np.flatnonzero(np.all(np.isfinite(mid), axis=1))
                if ok.size:
                    shoulders.append(mid[ok[0], :2])
        if shoulders:
            bases[s, :2] = np.mean(shoulders, axis=0)
        else:  # as in sort_bins: 23 cm behind the hand start, 17 cm towards the body's middle
            side = 1.0 if hand_side == "right" else -1.0
            left = np.array([-u[1], u[0]])
            bases[s, :2] = starts[s, :2] - _BASE_BEHIND_M * u + side * _BASE_SIDE_M * left

    rates = [tr.rate_hz for tr in trajs if tr.rate_hz > 0]
    rate = float(np.median(rates)) if rates else (base.rate_hz if base is not None else 30.0)
    hands = np.concatenate([tr.hand for tr in trajs])
    hands = hands[np.all(np.isfinite(hands), axis=1)]
    allp = np.concatenate([hands, targets, starts])
    low = allp.min(axis=0) - _WORKSPACE_MARGIN_M
    high = allp.max(axis=0) + _WORKSPACE_MARGIN_M
    goals = clear_goals(targets, starts, targets, _GOAL_LIFT_M)
    meta = {"source": "fit_layout", "n_reaches": len(trajs)}

    if base is not None:
        return dataclasses.replace(
            base,
            name=name,
            targets=targets,
            target_radius_m=radius,
            starts=starts if len(starts) == base.n_starts else base.starts,
            workspace_low=np.minimum(base.workspace_low, low),
            workspace_high=np.maximum(base.workspace_high, high),
            robot_goals=goals if base.kind == "bins" else base.robot_goals,
            rate_hz=rate,
            meta={**base.meta, **meta, "base": base.name},
        )
    proj = float(((targets[:, :2] - centre) @ u).max())
    robot_xy = centre + (proj + _ROBOT_BEYOND_M) * u
    lo_xy = np.minimum(targets[:, :2].min(axis=0), starts[:, :2].min(axis=0))
    hi_xy = np.maximum(targets[:, :2].max(axis=0), starts[:, :2].max(axis=0))
    return Layout(
        name=name,
        kind="bins",
        targets=targets,
        target_names=tuple(names),
        target_radius_m=radius,
        starts=starts,
        start_radius_m=float(start_radius),
        human_bases=bases,
        posture="standing" if table_z >= 0.8 else "seated",
        table_height_m=table_z,
        table_center=[*(0.5 * (lo_xy + hi_xy)), table_z],
        table_size_m=tuple(float(v) for v in np.maximum(hi_xy - lo_xy + 0.30, 0.50)),
        robot_base=[*robot_xy, table_z],
        robot_yaw_rad=float(math.atan2(-u[1], -u[0])),
        robot_goals=goals,
        workspace_low=low,
        workspace_high=high,
        rate_hz=rate,
        default_sensor="none",
        free_start=free,
        hand_side=hand_side,
        meta=meta,
    )
