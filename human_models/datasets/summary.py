"""What a converted dataset holds, in numbers: ``reach-envs fetch NAME --summary``.

Reaches, targets, people, frame rate, reach duration (first to last frame, s) and the spread of
where reaches start (the first finite hand point): within people (pooled SD about each person's
own mean start) and between people (SD of the per-person mean starts), per axis, in cm
(`human_models.realism.within_person_sd`, `between_person_sd`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from human_models.data import ReachDataset
from human_models.realism import between_person_sd, first_hand_points, within_person_sd

#: Target names printed before the list is cut with "...".
_NAMES_SHOWN = 8


@dataclass(frozen=True)
class DatasetSummary:
    """The summary of one dataset (units in the names).

    Attributes:
        n_reaches, n_targets, n_people: counts.
        target_names, people: the names.
        rate_hz: the frame rate (Hz).
        reaches_per_person: (min, max) reaches of one person.
        duration_s: (median, 5th, 95th percentile) reach duration (s).
        start_within_cm, start_between_cm: (3,) start SD per axis (x, y, z), cm.
    """

    n_reaches: int
    n_targets: int
    n_people: int
    target_names: tuple[str, ...]
    people: tuple[str, ...]
    rate_hz: float
    reaches_per_person: tuple[int, int]
    duration_s: tuple[float, float, float]
    start_within_cm: np.ndarray
    start_between_cm: np.ndarray


def summarize(ds: ReachDataset) -> DatasetSummary:
    """The `DatasetSummary` of `ds` (reaches without a finite hand frame are left out of the
    start spreads).

    Raises:
        ValueError: an empty dataset.
    """
    if len(ds) == 0:
        raise ValueError("the dataset has no reaches to summarize")
    pts, people = first_hand_points(ds)
    durations = np.array([float(tr.t[-1] - tr.t[0]) for tr in ds])
    counts = [sum(tr.subject == s for tr in ds) for s in ds.subjects]
    med, lo, hi = np.percentile(durations, [50, 5, 95])
    return DatasetSummary(
        n_reaches=len(ds),
        n_targets=ds.layout.n_targets,
        n_people=len(ds.subjects),
        target_names=tuple(ds.layout.target_names),
        people=tuple(ds.subjects),
        rate_hz=float(ds.layout.rate_hz),
        reaches_per_person=(min(counts), max(counts)),
        duration_s=(float(med), float(lo), float(hi)),
        start_within_cm=100.0 * within_person_sd(pts, people),
        start_between_cm=100.0 * between_person_sd(pts, people),
    )


def _axes(sd_cm: np.ndarray) -> str:
    x, y, z = (f"{v:.1f}" for v in sd_cm)
    return f"{x} / {y} / {z} cm"


def summary_text(ds: ReachDataset) -> str:
    """The summary of `ds` as the lines ``reach-envs fetch NAME --summary`` prints."""
    s = summarize(ds)
    names = ", ".join(s.target_names[:_NAMES_SHOWN])
    names += ", ..." if s.n_targets > _NAMES_SHOWN else ""
    med, lo, hi = s.duration_s
    return "\n".join(
        [
            f"{s.n_reaches} reaches, {s.n_targets} targets ({names}), subjects "
            f"{list(s.people)}, {s.rate_hz:g} Hz",
            f"reaches per person: {s.reaches_per_person[0]}-{s.reaches_per_person[1]}; "
            f"reach duration: median {med:.2f} s (5-95 %: {lo:.2f}-{hi:.2f} s)",
            f"start spread (SD x / y / z): within people {_axes(s.start_within_cm)}, "
            f"between people {_axes(s.start_between_cm)}",
        ]
    )
