"""The data model: one reach (`ReachTrajectory`) and reaches with their layout (`ReachDataset`).

Units everywhere: metres, seconds, radians; world frame z-up (see `human_models.layouts`).
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, overload

import numpy as np

from human_models.errors import RecordedDataError
from human_models.fileio import atomic_open
from human_models.layouts import Layout

#: Order of the 13 upper-body joints of `ReachTrajectory.joints` (FST-Trans's skeleton).
JOINT_NAMES: tuple[str, ...] = (
    "neck",
    "clavicle_l",
    "clavicle_r",
    "shoulder_l",
    "shoulder_r",
    "elbow_l",
    "elbow_r",
    "wrist_l",
    "wrist_r",
    "hand_l",
    "hand_r",
    "fingertip_l",
    "fingertip_r",
)
N_JOINTS = len(JOINT_NAMES)

#: Order of `ReachTrajectory.arm_angles` (PFT's arm DOFs, Pérez-D'Arpino & Shah 2015, Sec. III).
ARM_ANGLE_NAMES: tuple[str, ...] = (
    "shoulder_roll",
    "shoulder_pitch",
    "shoulder_yaw",
    "elbow",
    "hand_roll",
    "hand_pitch",
)

SplitKind = Literal["random", "subject", "target"]
SPLIT_KINDS: tuple[str, ...] = ("random", "subject", "target")

DATASET_FORMAT = "reach-envs/dataset"
DATASET_VERSION = 1


def _frozen_array(a: Any, dtype: Any = np.float64) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class ReachTrajectory:
    """One reach, sampled at the sensor's rate.

    Attributes:
        t: (T,) time in seconds from the reach's first frame (strictly increasing).
        hand: (T, 3) hand position in metres, world frame; dropouts are NaN rows.
        joints: (T, 13, 3) upper-body skeleton in metres (order `JOINT_NAMES`) or None.
        arm_angles: (T, 6) reaching arm's angles in radians (order `ARM_ANGLE_NAMES`) or None.
        target: index of the reached target in the layout.
        start: index of the start position in the layout, or -1 for a free start.
        subject: subject identifier.
        layout: name of the layout the reach belongs to.
        meta: provenance and extras (``source``, ``rate_hz``, ``sensor``, ``sequence``,
            ``step``...); JSON-serializable values only.
    """

    t: np.ndarray
    hand: np.ndarray
    target: int
    start: int = -1
    subject: str = "s0"
    layout: str = ""
    joints: np.ndarray | None = None
    arm_angles: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        t = _frozen_array(self.t)
        hand = _frozen_array(self.hand)
        if t.ndim != 1 or t.size == 0:
            raise ValueError(f"t must be a non-empty 1-D array of seconds, got shape {t.shape}")
        if hand.shape != (t.size, 3):
            raise ValueError(f"hand must have shape (T, 3) = ({t.size}, 3), got {hand.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise ValueError("t must be finite and strictly increasing (seconds)")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "hand", hand)
        if self.joints is not None:
            joints = _frozen_array(self.joints)
            if joints.shape != (t.size, N_JOINTS, 3):
                raise ValueError(
                    f"joints must have shape (T, {N_JOINTS}, 3) = ({t.size}, {N_JOINTS}, 3), "
                    f"got {joints.shape}"
                )
            object.__setattr__(self, "joints", joints)
        if self.arm_angles is not None:
            ang = _frozen_array(self.arm_angles)
            if ang.shape != (t.size, 6):
                raise ValueError(f"arm_angles must have shape (T, 6), got {ang.shape}")
            object.__setattr__(self, "arm_angles", ang)
        object.__setattr__(self, "target", int(self.target))
        object.__setattr__(self, "start", int(self.start))
        object.__setattr__(self, "subject", str(self.subject))
        object.__setattr__(self, "layout", str(self.layout))
        object.__setattr__(self, "meta", dict(self.meta))

    def __len__(self) -> int:
        return int(self.t.size)

    def __repr__(self) -> str:
        parts = [f"T={len(self)}", f"hand={self.hand.shape}"]
        if self.joints is not None:
            parts.append(f"joints={self.joints.shape}")
        if self.arm_angles is not None:
            parts.append(f"arm_angles={self.arm_angles.shape}")
        parts += [
            f"target={self.target}",
            f"start={self.start}",
            f"subject={self.subject!r}",
            f"layout={self.layout!r}",
            f"duration_s={self.duration_s:.3f}",
        ]
        return f"ReachTrajectory({', '.join(parts)})"

    @property
    def duration_s(self) -> float:
        """Time from the first to the last frame, in seconds."""
        return float(self.t[-1] - self.t[0])

    @property
    def rate_hz(self) -> float:
        """Sampling rate in Hz (from ``meta['rate_hz']``, else the median frame interval)."""
        if "rate_hz" in self.meta:
            return float(self.meta["rate_hz"])
        return float(1.0 / np.median(np.diff(self.t))) if len(self) > 1 else 0.0

    def replace(self, **changes: Any) -> ReachTrajectory:
        """A copy with some fields changed (the record itself is frozen)."""
        return dataclasses.replace(self, **changes)

    def equals(self, other: ReachTrajectory) -> bool:
        """Exact equality of every array (NaN equal to NaN) and every scalar field."""

        def same(a: np.ndarray | None, b: np.ndarray | None) -> bool:
            if a is None or b is None:
                return a is None and b is None
            return a.shape == b.shape and bool(np.array_equal(a, b, equal_nan=True))

        return (
            same(self.t, other.t)
            and same(self.hand, other.hand)
            and same(self.joints, other.joints)
            and same(self.arm_angles, other.arm_angles)
            and (self.target, self.start, self.subject, self.layout)
            == (other.target, other.start, other.subject, other.layout)
            and json.dumps(self.meta, sort_keys=True) == json.dumps(other.meta, sort_keys=True)
        )


class ReachDataset(Sequence[ReachTrajectory]):
    """Reaches and the `Layout` they were recorded in.

    Indexing gives a `ReachTrajectory`; slicing or `subset` gives a `ReachDataset` that keeps the
    layout. ``meta`` carries provenance (source, sensor, seed, package version...).
    """

    def __init__(
        self,
        trajectories: Iterable[ReachTrajectory],
        layout: Layout,
        meta: dict[str, Any] | None = None,
    ) -> None:
        self._trajs: tuple[ReachTrajectory, ...] = tuple(trajectories)
        self.layout = layout
        self.meta: dict[str, Any] = dict(meta or {})
        k = layout.n_targets
        for i, tr in enumerate(self._trajs):
            if not isinstance(tr, ReachTrajectory):
                raise TypeError(f"item {i} is a {type(tr).__name__}, expected ReachTrajectory")
            if not 0 <= tr.target < k:
                raise ValueError(
                    f"trajectory {i} has target {tr.target}, but layout {layout.name!r} has "
                    f"{k} targets (0..{k - 1})"
                )

    # -- Sequence protocol -------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self._trajs)

    @overload
    def __getitem__(self, index: int) -> ReachTrajectory: ...

    @overload
    def __getitem__(self, index: slice) -> ReachDataset: ...

    def __getitem__(self, index: int | slice) -> ReachTrajectory | ReachDataset:
        if isinstance(index, slice):
            return ReachDataset(self._trajs[index], self.layout, self.meta)
        return self._trajs[index]

    def __iter__(self) -> Iterator[ReachTrajectory]:
        return iter(self._trajs)

    def __repr__(self) -> str:
        return (
            f"ReachDataset(n={len(self)}, layout={self.layout.name!r}, "
            f"targets={self.layout.n_targets}, subjects={len(self.subjects)})"
        )

    # -- views ---------------------------------------------------------------------------------
    @property
    def trajectories(self) -> tuple[ReachTrajectory, ...]:
        """All reaches, in order."""
        return self._trajs

    @property
    def targets(self) -> np.ndarray:
        """(N,) target index of every reach."""
        return np.array([tr.target for tr in self._trajs], dtype=np.int64)

    @property
    def starts(self) -> np.ndarray:
        """(N,) start index of every reach (-1 for free starts)."""
        return np.array([tr.start for tr in self._trajs], dtype=np.int64)

    @property
    def subjects(self) -> tuple[str, ...]:
        """Distinct subject ids, sorted."""
        return tuple(sorted({tr.subject for tr in self._trajs}))

    def motion_classes(self) -> np.ndarray:
        """(N,) PFT motion class of every reach: ``max(start, 0) * K + target``."""
        k = self.layout.n_targets
        return np.array([max(tr.start, 0) * k + tr.target for tr in self._trajs], dtype=np.int64)

    def subset(self, indices: Iterable[int]) -> ReachDataset:
        """The reaches at `indices`, in that order, with the same layout and meta."""
        return ReachDataset([self._trajs[int(i)] for i in indices], self.layout, self.meta)

    def equals(self, other: ReachDataset) -> bool:
        """Exact equality of layouts, meta and every trajectory."""
        return (
            len(self) == len(other)
            and self.layout.equals(other.layout)
            and json.dumps(self.meta, sort_keys=True) == json.dumps(other.meta, sort_keys=True)
            and all(a.equals(b) for a, b in zip(self, other, strict=True))
        )

    # -- splits --------------------------------------------------------------------------------
    def split_indices(
        self,
        kind: SplitKind = "random",
        *,
        seed: int = 0,
        n_train_per_class: int | None = None,
        test_fraction: float = 0.5,
        test_subjects: Sequence[str] | None = None,
        test_targets: Sequence[int] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Deterministic train/test index arrays (sorted) for a seed.

        - ``random``: PFT's repeated random sub-sampling (Pérez-D'Arpino & Shah 2015, Sec. V):
          per motion class, ``n_train_per_class`` reaches (or ``1 - test_fraction`` of them) drawn
          without replacement for training, the rest for testing.
        - ``subject``: ``test_subjects`` (or a ``test_fraction`` of the subjects drawn by seed)
          held out.
        - ``target``: held-out targets, as in HINT: ``test_targets`` (or a ``test_fraction`` of
          targets drawn by seed) appear only in the test split.
        """
        if kind not in SPLIT_KINDS:
            raise ValueError(f"unknown split kind {kind!r}; expected one of {SPLIT_KINDS}")
        if not 0.0 < test_fraction < 1.0:
            raise ValueError(f"test_fraction must be in (0, 1), got {test_fraction}")
        rng = np.random.default_rng(seed)
        n = len(self)
        is_test = np.zeros(n, dtype=bool)
        if kind == "random":
            classes = self.motion_classes()
            for c in np.unique(classes):
                idx = np.flatnonzero(classes == c)
                idx = idx[rng.permutation(idx.size)]
                if n_train_per_class is None:
                    n_train = idx.size - max(1, round(test_fraction * idx.size))
                else:
                    if n_train_per_class >= idx.size:
                        raise ValueError(
                            f"motion class {c} has {idx.size} reaches; n_train_per_class="
                            f"{n_train_per_class} leaves none to test: synthesize more reaches "
                            "or lower n_train_per_class"
                        )
                    n_train = n_train_per_class
                is_test[idx[n_train:]] = True
        elif kind == "subject":
            subjects = self.subjects
            if test_subjects is None:
                if len(subjects) < 2:
                    raise ValueError("a subject split needs at least two subjects")
                n_test = min(len(subjects) - 1, max(1, round(test_fraction * len(subjects))))
                test_subjects = [subjects[i] for i in rng.permutation(len(subjects))[:n_test]]
            unknown = set(test_subjects) - set(subjects)
            if unknown:
                raise ValueError(f"unknown test subjects {sorted(unknown)}; have {subjects}")
            held = set(test_subjects)
            is_test = np.array([tr.subject in held for tr in self._trajs], dtype=bool)
        else:
            present = np.unique(self.targets)
            if test_targets is None:
                n_test = min(present.size - 1, max(1, round(test_fraction * present.size)))
                test_targets = present[rng.permutation(present.size)[:n_test]].tolist()
            held_t = {int(k) for k in test_targets}
            is_test = np.isin(self.targets, sorted(held_t))
        return np.flatnonzero(~is_test), np.flatnonzero(is_test)

    def split(self, kind: SplitKind = "random", **kwargs: Any) -> tuple[ReachDataset, ReachDataset]:
        """Train and test `ReachDataset`s; see `split_indices` for the arguments."""
        train, test = self.split_indices(kind, **kwargs)
        return self.subset(train), self.subset(test)

    # -- storage -------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the dataset to one ``.npz`` file, atomically (temporary file + rename).

        Arrays are stored concatenated with per-reach offsets; metadata and the layout as JSON.
        `load` gives back an equal dataset (`equals`), bit for bit.
        """
        path = Path(path)
        if path.suffix != ".npz":
            path = (
                path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
            )
        lengths = np.array([len(tr) for tr in self._trajs], dtype=np.int64)
        has_joints = np.array([tr.joints is not None for tr in self._trajs], dtype=bool)
        has_angles = np.array([tr.arm_angles is not None for tr in self._trajs], dtype=bool)

        def cat(arrs: list[np.ndarray], shape: tuple[int, ...]) -> np.ndarray:
            return np.concatenate(arrs) if arrs else np.zeros((0, *shape))

        records = [
            {
                "target": tr.target,
                "start": tr.start,
                "subject": tr.subject,
                "layout": tr.layout,
                "meta": tr.meta,
            }
            for tr in self._trajs
        ]
        header = {
            "format": DATASET_FORMAT,
            "version": DATASET_VERSION,
            "meta": self.meta,
            "layout": self.layout.to_dict(),
            "records": records,
        }
        arrays: dict[str, np.ndarray] = {
            "header": np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8),
            "lengths": lengths,
            "has_joints": has_joints,
            "has_angles": has_angles,
            "t": cat([tr.t for tr in self._trajs], ()),
            "hand": cat([tr.hand for tr in self._trajs], (3,)),
            "joints": cat([tr.joints for tr in self._trajs if tr.joints is not None], (13, 3)),
            "arm_angles": cat(
                [tr.arm_angles for tr in self._trajs if tr.arm_angles is not None], (6,)
            ),
        }
        with atomic_open(path, "wb") as fh:
            # allow_pickle: numpy's default, named so that **arrays fills only the arrays
            np.savez_compressed(fh, allow_pickle=True, **arrays)
        return path

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> ReachDataset:
        """Read a dataset written by `save`. Raises `RecordedDataError` on a malformed file, one
        that would inflate beyond `MAX_NPZ_BYTES` or a coordinate beyond `MAX_COORDINATE_M`
        (`human_models.recorded.npz`)."""
        from human_models.recorded.npz import check_npz_size, check_physical_bounds

        path = Path(path)
        check_npz_size(path)
        arrays = _read_arrays(path)
        header, layout = _read_header(path, arrays)
        trajs = _read_trajectories(path, arrays, header.get("records", []))
        try:
            ds = cls(trajs, layout, header.get("meta", {}))
        except ValueError as exc:
            raise RecordedDataError(path, "records", str(exc)) from exc
        check_physical_bounds(ds, path)
        return ds


def _read_arrays(path: Path) -> dict[str, np.ndarray]:
    """Every array of the ``.npz`` file `path` (those `ReachDataset.save` always writes checked)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            files = set(z.files)
            need = {"header", "lengths", "has_joints", "has_angles", "t", "hand"}
            if not need <= files:
                raise RecordedDataError(
                    path,
                    "arrays",
                    f"missing {sorted(need - files)}; is this a reach-envs "
                    "dataset written by ReachDataset.save?",
                )
            return {k: z[k] for k in files}
    except RecordedDataError:
        raise
    except Exception as exc:  # zipfile/pickle/OSError: report the file, keep the cause
        raise RecordedDataError(path, "file", f"not a readable .npz archive ({exc})") from exc


def _read_header(path: Path, arrays: dict[str, np.ndarray]) -> tuple[dict[str, Any], Layout]:
    """The JSON header (format and version checked) and its layout."""
    from human_models.fileio import BoundedReadError, loads_bounded

    try:  # nesting checked before the parser recurses
        header = loads_bounded(arrays["header"].tobytes(), "header", "re-save the dataset")
    except BoundedReadError as exc:
        raise RecordedDataError(path, "header", str(exc)) from None
    if header.get("format") != DATASET_FORMAT:
        raise RecordedDataError(
            path, "header.format", f"expected {DATASET_FORMAT!r}, got {header.get('format')!r}"
        )
    if header.get("version") != DATASET_VERSION:
        raise RecordedDataError(
            path,
            "header.version",
            f"expected {DATASET_VERSION}, got {header.get('version')!r}",
        )
    try:
        layout = Layout.from_dict(header["layout"])
    except (KeyError, TypeError, ValueError) as exc:
        raise RecordedDataError(path, "header.layout", f"invalid layout ({exc})") from exc
    return header, layout


def _read_trajectories(
    path: Path, arrays: dict[str, np.ndarray], records: list[dict[str, Any]]
) -> list[ReachTrajectory]:
    """The reaches: rows of the concatenated arrays cut by ``lengths``, fields from `records`."""
    lengths = arrays["lengths"].astype(np.int64)
    hj, ha = arrays["has_joints"].astype(bool), arrays["has_angles"].astype(bool)
    n_total = int(lengths.sum())
    if not (len(records) == lengths.size == hj.size == ha.size):
        raise RecordedDataError(
            path, "lengths", f"{lengths.size} lengths for {len(records)} records"
        )
    for name, arr, rows in (
        ("t", arrays["t"], n_total),
        ("hand", arrays["hand"], n_total),
        ("joints", arrays.get("joints"), int(lengths[hj].sum())),
        ("arm_angles", arrays.get("arm_angles"), int(lengths[ha].sum())),
    ):
        if arr is not None and arr.shape[:1] != (rows,):
            raise RecordedDataError(
                path, name, f"expected {rows} rows, got array of shape {arr.shape}"
            )
    ends = np.cumsum(lengths)
    starts = ends - lengths
    jo = np.concatenate([[0], np.cumsum(lengths * hj)])
    ao = np.concatenate([[0], np.cumsum(lengths * ha)])
    trajs = []
    for i, rec in enumerate(records):
        a, b = int(starts[i]), int(ends[i])
        try:
            trajs.append(
                ReachTrajectory(
                    t=arrays["t"][a:b],
                    hand=arrays["hand"][a:b],
                    joints=arrays["joints"][jo[i] : jo[i + 1]] if hj[i] else None,
                    arm_angles=arrays["arm_angles"][ao[i] : ao[i + 1]] if ha[i] else None,
                    target=rec["target"],
                    start=rec["start"],
                    subject=rec["subject"],
                    layout=rec["layout"],
                    meta=rec["meta"],
                )
            )
        except (KeyError, TypeError, ValueError) as exc:
            raise RecordedDataError(path, f"trajectory {i}", str(exc)) from exc
    return trajs
