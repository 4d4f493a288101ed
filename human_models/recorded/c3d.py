"""The C3D reader of recorded reaches (motion capture; needs ``pip install reach-envs[mocap]``).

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
every reach of the file. The file is read with ezc3d, imported only when a C3D file is read.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from human_models.data import JOINT_NAMES
from human_models.errors import RecordedDataError
from human_models.recorded.raw import SCALE_TO_M, UNITS, RawReach

#: A reach cut from the capture: first and last frame (inclusive), target label, where it was set.
_Segment = tuple[int, int, str, str]


#: largest C3D file read, bytes (checked before ezc3d reads it whole)
MAX_C3D_BYTES = 256 << 20


def read_c3d(
    path: Path,
    scale_default: float,
    marker_map: Mapping[str, str] | None,
    rate_hz: float | None,
    hand_side: str,
    kw: Mapping[str, Any],
) -> tuple[list[RawReach], float]:
    """The reaches of the C3D file `path` and the capture rate (Hz).

    Args:
        scale_default: metres per unit when the file has no ``POINT:UNITS``.
        marker_map: marker label -> ``"hand"`` or a joint name.
        rate_hz: overrides ``POINT:RATE``.
        hand_side: ``right`` or ``left``: events of the other hand's context are ignored.
        kw: ``target``, ``segments``, ``start``, ``subject`` (module docstring).

    Raises:
        ImportError: ezc3d is not installed.
        ValueError: a bad `marker_map` or ``segments`` entry.
        RecordedDataError: a malformed file, one over `MAX_C3D_BYTES`, or a time outside
            the recording.
    """
    size = path.stat().st_size
    if size > MAX_C3D_BYTES:
        raise RecordedDataError(
            path,
            "file",
            f"{size} bytes, more than the {MAX_C3D_BYTES}-byte limit of a C3D "
            "recording; cut the capture into shorter trials",
        )
    ezc3d = _import_ezc3d()
    markers = _check_marker_map(marker_map)
    has_joints = any(role != "hand" for role in markers.values())
    try:
        c = ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises RuntimeError/IOError on bad files
        raise RecordedDataError(path, "file", f"not a readable C3D file ({exc})") from exc
    params = c["parameters"]
    index = _marker_index(path, params, markers)
    rate = _rate(path, params, rate_hz)
    xyz = _points(path, c, _scale(path, params, scale_default))
    hand = xyz[:, index["hand"]]
    joints = xyz[:, [index[j] for j in JOINT_NAMES]] if has_joints else None
    clock = _Clock(path, rate, int(c["header"]["points"]["first_frame"]), xyz.shape[0])
    segs = _segments(path, params, clock, hand_side, kw)
    subj = _param(params, "SUBJECTS", "NAMES")
    subject = str(kw.get("subject") or (subj[0] if subj is not None and len(subj) else "") or "")
    subject = subject.strip() or path.stem
    start = int(kw.get("start", -1))
    times = (clock.first + np.arange(clock.n)) / rate
    out = []
    for k, (a, b, target, w) in enumerate(segs):
        if b < a:
            raise RecordedDataError(path, w, f"reach ends (frame {b}) before it starts ({a})")
        cut = slice(a, b + 1)
        out.append(
            RawReach(
                f"{path.stem}:{k}",
                w,
                target,
                start,
                subject,
                times[cut],
                hand[cut],
                None if joints is None else joints[cut],
            )
        )
    return out, rate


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


def _check_marker_map(marker_map: Mapping[str, str] | None) -> Mapping[str, str]:
    """`marker_map`, checked: one hand marker, and the 13 joints or none."""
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
    return marker_map


def _marker_index(path: Path, params: Any, marker_map: Mapping[str, str]) -> dict[str, int]:
    """Role (``hand`` or a joint) -> marker index in the file."""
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
    return index


def _rate(path: Path, params: Any, rate_hz: float | None) -> float:
    rate_v = _param(params, "POINT", "RATE")
    rate = float(rate_hz) if rate_hz else float(np.ravel(rate_v)[0]) if rate_v is not None else 0.0
    if not rate > 0:
        raise RecordedDataError(path, "POINT:RATE", f"expected a rate > 0 Hz, got {rate_v!r}")
    return rate


def _scale(path: Path, params: Any, scale_default: float) -> float:
    """Metres per unit of the file's points."""
    unit_v = _param(params, "POINT", "UNITS")
    unit = str(unit_v[0]).strip().lower() if unit_v is not None and len(unit_v) else ""
    if unit and unit not in SCALE_TO_M:
        raise RecordedDataError(path, "POINT:UNITS", f"unknown units {unit!r}; expected {UNITS}")
    return SCALE_TO_M[unit] if unit else scale_default


def _points(path: Path, c: Any, scale: float) -> np.ndarray:
    """(frames, markers, 3) marker positions in metres, NaN where the residual is < 0."""
    pts = np.array(c["data"]["points"], dtype=np.float64)  # (4, markers, frames)
    n = pts.shape[2] if pts.ndim == 3 else 0
    if n == 0:
        raise RecordedDataError(path, "data.points", "no frames in the file")
    try:
        res = np.asarray(c["data"]["meta_points"]["residuals"], dtype=np.float64)
        pts[:3][np.broadcast_to(res < 0, pts[:3].shape)] = np.nan
    except (KeyError, TypeError, ValueError):
        pass
    return pts[:3].transpose(2, 1, 0) * scale


@dataclass(frozen=True)
class _Clock:
    """The capture's frames: `n` of them, the first numbered `first`, at `rate` Hz."""

    path: Path
    rate: float
    first: int
    n: int

    def frame(self, time_s: float, where: str) -> int:
        """Index (0..n-1) of the frame at `time_s` seconds on the file's clock."""
        f = round(float(time_s) * self.rate) - self.first
        if not 0 <= f < self.n:
            raise RecordedDataError(
                self.path,
                where,
                f"time {time_s!r} s is outside the recording ({self.first / self.rate:g} to "
                f"{(self.first + self.n - 1) / self.rate:g} s)",
            )
        return f


def _segments(
    path: Path, params: Any, clock: _Clock, hand_side: str, kw: Mapping[str, Any]
) -> list[_Segment]:
    """The reaches: from ``segments=``, else ``target=``, else the events."""
    segs: list[_Segment] = []
    if "segments" in kw:
        for i, seg in enumerate(kw["segments"]):
            try:
                t0, t1, target = seg
            except (TypeError, ValueError):
                raise ValueError(
                    f"segments[{i}] = {seg!r}; expected (t_start_s, t_end_s, target)"
                ) from None
            w = f"segments[{i}]"
            segs.append((clock.frame(t0, w), clock.frame(t1, w), str(target), w))
        return segs
    if "target" in kw:
        return [(0, clock.n - 1, str(kw["target"]), "target=")]
    return _event_segments(path, params, clock, hand_side)


def _events(params: Any, hand_side: str) -> list[tuple[float, int, str]]:
    """(time in seconds, index, label) of the events of this hand's context, in time order."""
    ev_labels = [str(s).strip() for s in (_param(params, "EVENT", "LABELS") or [])]
    ev_times = _param(params, "EVENT", "TIMES")
    ev_ctx = list(_param(params, "EVENT", "CONTEXTS") or [""] * len(ev_labels))
    events = []
    if ev_labels:
        tt = np.asarray(ev_times, dtype=np.float64).reshape(2, -1)  # (minutes, seconds)
        ctx_ok = ("", "general", hand_side)
        for i, lab in enumerate(ev_labels):
            if str(ev_ctx[i]).strip().lower() in ctx_ok:
                events.append((60.0 * tt[0, i] + tt[1, i], i, lab))
    events.sort()
    return events


def _event_segments(path: Path, params: Any, clock: _Clock, hand_side: str) -> list[_Segment]:
    segs: list[_Segment] = []
    open_: tuple[int, str, str] | None = None
    for time_s, i, lab in _events(params, hand_side):
        w = f"EVENT {i} ({lab!r} at {time_s:g} s)"
        if lab.startswith("start:"):
            f = clock.frame(time_s, w)
            if open_ is not None:
                segs.append((open_[0], f - 1, open_[1], open_[2]))
            target = lab[len("start:") :].strip()
            if not target:
                raise RecordedDataError(path, w, "expected 'start:<target name or index>'")
            open_ = (f, target, w)
        elif lab == "end":
            if open_ is None:
                raise RecordedDataError(path, w, "an 'end' event with no open reach")
            segs.append((open_[0], clock.frame(time_s, w), open_[1], open_[2]))
            open_ = None
    if open_ is not None:
        segs.append((open_[0], clock.n - 1, open_[1], open_[2]))
    if not segs:
        raise RecordedDataError(
            path,
            "EVENT:LABELS",
            "no reach found: mark each reach with an event 'start:<target>' (optionally "
            "closed by 'end'), or pass target= or segments=",
        )
    return segs
