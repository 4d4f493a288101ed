"""Converter of ``kinect_intent`` (``data/human_kinect.pkl``, a joblib pickle) to a `ReachDataset`.

The file is a dict with parts ``train``, ``valid`` and ``test``; each part is a dict whose
``traj`` is a list of (T, 3) right-arm positions in cm and whose ``action`` is each trajectory's
label 0-11 of the card-making task's 12 actions (the repository's ``data/README.md`` numbers them
1-12). The six "reach and take" actions go to items at fixed places: they are the targets. The
``train`` and ``valid`` parts are actor A, ``test`` is actor B.

The pickle is code: `convert` is only ever called on a file whose SHA-256 matched the pinned one
(`human_models.datasets.load_dataset`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from human_models.data import ReachDataset, ReachTrajectory
from human_models.datasets.common import check_rate, fitted_dataset
from human_models.errors import RecordedDataError

#: Assumed, approximate frame rate (Hz): the file has no time stamps and its repository's
#: README states no rate.
KINECT_RATE_HZ = 20.0
#: Metres per unit of the file's positions (cm).
CM_TO_M = 0.01
#: The reach-and-take actions (0-based) and their items, in target order (data/README.md:
#: take the card, the red sharpie, the Baymax card, the scissors, the glue stick, the black
#: sharpie).
REACH_ACTIONS: dict[int, str] = {
    0: "card",
    1: "red_sharpie",
    3: "baymax",
    4: "scissors",
    6: "glue_stick",
    9: "black_sharpie",
}
TARGET_NAMES: tuple[str, ...] = tuple(REACH_ACTIONS.values())
N_ACTIONS = 12
#: The file's parts and whose they are.
PART_SUBJECTS: dict[str, str] = {"train": "A", "valid": "A", "test": "B"}


def convert(path: Path, rate_hz: float | None = None) -> ReachDataset:
    """The reach-and-take trajectories of the verified file `path` (cm -> m, frames at
    `rate_hz`, default `KINECT_RATE_HZ`), subjects ``A`` and ``B``, with a fitted layout.

    Raises:
        RecordedDataError: a part, key or trajectory not as described above.
        ImportError: joblib is not installed.
    """
    rate = check_rate(rate_hz, KINECT_RATE_HZ)
    data = _unpickle(path)
    if not isinstance(data, Mapping):
        kind = type(data).__name__
        raise RecordedDataError(path, "file", f"expected a dict of parts, got a {kind}")
    trajs: list[ReachTrajectory] = []
    for part, subject in PART_SUBJECTS.items():
        trajs += _part_reaches(path, data, part, subject, rate)
    meta = {"units_in_file": "cm", "rate_hz": rate, "parts": list(PART_SUBJECTS)}
    return fitted_dataset(path, "kinect_intent", trajs, meta)


def _unpickle(path: Path) -> Any:
    try:
        import joblib
    except ImportError as exc:  # a dependency of scikit-learn, itself a dependency
        raise ImportError("reading kinect_intent needs joblib: pip install joblib") from exc
    try:
        return joblib.load(path)
    except Exception as exc:  # EOFError, UnpicklingError, ...: report the file
        raise RecordedDataError(path, "file", f"not a readable joblib pickle ({exc})") from exc


def _part_reaches(
    path: Path, data: Mapping[str, Any], part: str, subject: str, rate: float
) -> list[ReachTrajectory]:
    """The reach-and-take trajectories of one part of the file."""
    if part not in data:
        raise RecordedDataError(path, part, f"missing part {part!r}; the file has {sorted(data)}")
    section = data[part]
    if not isinstance(section, Mapping) or not {"traj", "action"} <= set(section):
        raise RecordedDataError(path, part, "expected a dict with keys 'traj' and 'action'")
    trajs, actions = section["traj"], section["action"]
    if len(trajs) != len(actions):
        raise RecordedDataError(
            path, part, f"{len(trajs)} trajectories but {len(actions)} action labels"
        )
    out = []
    for i, (traj, action) in enumerate(zip(trajs, actions, strict=True)):
        a = _action(path, f"{part}.action[{i}]", action)
        if a not in REACH_ACTIONS:
            continue
        hand = _positions(path, f"{part}.traj[{i}]", traj) * CM_TO_M
        meta = {
            "source": "dataset",
            "dataset": "kinect_intent",
            "part": part,
            "index": i,
            "action": a,
            "target_name": REACH_ACTIONS[a],
            "rate_hz": rate,
            "clean": False,
        }
        target = list(REACH_ACTIONS).index(a)
        t = np.arange(len(hand)) / rate
        out.append(
            ReachTrajectory(
                t=t, hand=hand, target=target, subject=subject, layout="kinect_intent", meta=meta
            )
        )
    return out


def _action(path: Path, where: str, value: Any) -> int:
    """An action label 0..11: an integer, or a per-frame array holding one value."""
    try:
        arr = np.unique(np.asarray(value, dtype=np.float64).ravel())
    except (TypeError, ValueError):
        arr = np.array([np.nan, np.nan])
    if arr.size != 1 or not float(arr[0]).is_integer() or not 0 <= arr[0] < N_ACTIONS:
        raise RecordedDataError(
            path, where, f"expected one action label 0..{N_ACTIONS - 1}, got {_short(value)}"
        )
    return int(arr[0])


def _positions(path: Path, where: str, value: Any) -> np.ndarray:
    """A (T, 3) array of positions (the file's unit)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise RecordedDataError(path, where, f"expected a (T, 3) array of numbers ({exc})") from exc
    if arr.ndim != 2 or arr.shape[1] != 3 or arr.shape[0] == 0:
        raise RecordedDataError(path, where, f"expected a (T, 3) array (cm), got shape {arr.shape}")
    return arr


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
