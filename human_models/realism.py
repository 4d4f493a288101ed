"""Kinematic measures of reaches, to put synthesized people beside recorded ones.

Every measure is computed the same way on any `ReachDataset`, recorded or synthesized:

- dropout frames are filled by linear interpolation, single-frame outliers removed by a 3-frame
  running median, and the path low-passed (4th-order zero-lag Butterworth, 6 Hz by default, the
  usual cut-off for human movement: Winter, "Biomechanics and Motor Control of Human Movement",
  2009, Ch. 2);
- the movement is the run of frames around the speed peak whose speed is at least 5 % of the
  peak (the usual onset/offset criterion of reaching studies), so a dwell at the target or a
  still lead-in is left out;
- movement duration (s), normalised time of peak speed (fraction of the movement) and
  straightness (straight-line distance over path length, 1 for a straight path) per reach;
- start-position spread within people (SD of a person's starts about their own mean) and between
  people (SD of the per-person mean start), per axis, in metres, for each start label then
  pooled; reaches that start where the previous one ended (chained layouts,
  ``meta['step'] > 0``) are left out;
- end-point scatter per target: RMS distance (m) of the end points from their mean.

Means carry bootstrap intervals (`human_models.stats.bootstrap_ci`, people as groups); the SDs
carry percentile intervals from resampling people.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Hashable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.signal import butter, sosfiltfilt

from human_models.data import ReachDataset, ReachTrajectory
from human_models.layouts import scene_rules
from human_models.stats import N_BOOT, MeanCI, bootstrap_ci

#: low-pass cut-off of the hand path (Hz; Winter 2009)
CUTOFF_HZ = 6.0
#: onset/offset threshold, fraction of the peak speed
ONSET_FRACTION = 0.05


@dataclass(frozen=True)
class ReachMeasures:
    """The measures of one reach.

    Attributes:
        duration_s: movement duration, onset to offset (s).
        peak_time_frac: time of peak speed as a fraction of the movement (0..1).
        straightness: straight-line distance over path length, onset to offset (0..1].
        start_m: (3,) hand position at onset (m).
        end_m: (3,) hand position at offset (m).
    """

    duration_s: float
    peak_time_frac: float
    straightness: float
    start_m: np.ndarray
    end_m: np.ndarray


def fill_dropouts(hand: np.ndarray) -> tuple[np.ndarray, slice]:
    """(T', 3) `hand` with NaN rows between valid frames linearly interpolated, and the slice of
    the original frames it covers (leading and trailing dropouts cut).

    Raises:
        ValueError: fewer than 4 valid frames.
    """
    ok = np.all(np.isfinite(hand), axis=1)
    idx = np.flatnonzero(ok)
    if idx.size < 4:
        raise ValueError(f"a reach needs at least 4 frames without dropout, got {idx.size}")
    keep = slice(int(idx[0]), int(idx[-1]) + 1)
    h, good = hand[keep], ok[keep]
    frames = np.arange(len(h))
    filled = np.column_stack([np.interp(frames, frames[good], h[good, a]) for a in range(3)])
    return filled, keep


def smooth(t: np.ndarray, hand: np.ndarray, cutoff_hz: float | None = CUTOFF_HZ) -> np.ndarray:
    """`hand` (T, 3) m through a 3-frame running median, then low-passed at `cutoff_hz`
    (zero-lag 4th-order Butterworth at the median frame rate of `t` s; skipped at or above the
    Nyquist rate); unchanged when `cutoff_hz` is None."""
    if cutoff_hz is None:
        return hand
    inner = np.median(np.stack([hand[:-2], hand[1:-1], hand[2:]]), axis=0)
    hand = np.vstack([hand[:1], inner, hand[-1:]])
    rate = 1.0 / float(np.median(np.diff(t)))
    if cutoff_hz >= 0.5 * rate:
        return hand
    sos = butter(2, cutoff_hz, fs=rate, output="sos")  # applied twice: 4th order, zero lag
    padlen = min(3 * (2 * len(sos) + 1), len(hand) - 1)
    return sosfiltfilt(sos, hand, axis=0, padlen=padlen)


def movement_window(speed: np.ndarray, fraction: float = ONSET_FRACTION) -> tuple[int, int, int]:
    """(onset, peak, offset) frame indices: the run of frames around the speed peak whose
    `speed` is at least `fraction` of the peak."""
    peak = int(np.argmax(speed))
    slow = speed < fraction * speed[peak]
    before = np.flatnonzero(slow[:peak])
    after = np.flatnonzero(slow[peak:])
    onset = int(before[-1]) + 1 if before.size else 0
    offset = peak + int(after[0]) - 1 if after.size else len(speed) - 1
    return onset, peak, offset


def reach_measures(
    traj: ReachTrajectory,
    *,
    cutoff_hz: float | None = CUTOFF_HZ,
    fraction: float = ONSET_FRACTION,
) -> ReachMeasures:
    """The `ReachMeasures` of one reach (module docstring); `cutoff_hz` None skips the filter.

    Raises:
        ValueError: fewer than 4 valid frames, or a hand that never moves.
    """
    hand, keep = fill_dropouts(traj.hand)
    t = traj.t[keep]
    hand = smooth(t, hand, cutoff_hz)
    speed = np.linalg.norm(np.gradient(hand, t, axis=0), axis=1)
    if not speed.max() > 1e-6:
        raise ValueError("the hand never moves in this reach (speed below 1 µm/s throughout)")
    on, peak, off = movement_window(speed, fraction)
    seg = hand[on : off + 1]
    length = float(np.linalg.norm(np.diff(seg, axis=0), axis=1).sum())
    chord = float(np.linalg.norm(seg[-1] - seg[0]))
    duration = float(t[off] - t[on])
    return ReachMeasures(
        duration_s=duration,
        peak_time_frac=float((t[peak] - t[on]) / duration) if duration > 0 else math.nan,
        straightness=chord / length if length > 0 else math.nan,
        start_m=seg[0].copy(),
        end_m=seg[-1].copy(),
    )


def _cells(people: Sequence[Hashable], groups: Sequence[Hashable] | None) -> np.ndarray:
    """(N,) integer code of each (person, group) pair."""
    g = [0] * len(people) if groups is None else list(groups)
    keys = [f"{p!r}\x00{k!r}" for p, k in zip(people, g, strict=True)]
    return np.unique(np.array(keys, dtype=object), return_inverse=True)[1].ravel()


def _cell_means(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(C, D) mean of `points` (N, D) in each cell 0..C-1 of `cells` (N,)."""
    n_cells = int(cells.max()) + 1 if cells.size else 0
    counts = np.maximum(np.bincount(cells, minlength=n_cells), 1).astype(np.float64)
    sums = np.stack([np.bincount(cells, points[:, a], n_cells) for a in range(points.shape[1])])
    return (sums / counts).T


def _pooled_sd(points: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """(D,) pooled SD of `points` (N, D) about their cell means (n - 1 degrees of freedom per
    cell); NaN when no cell has two points."""
    means = _cell_means(points, cells)
    n_cells = len(means)
    ss = ((points - means[cells]) ** 2).sum(axis=0)
    dof = float(points.shape[0] - n_cells)
    return np.sqrt(ss / dof) if dof > 0 else np.full(points.shape[1], math.nan)


def within_person_sd(
    points: np.ndarray, people: Sequence[Hashable], groups: Sequence[Hashable] | None = None
) -> np.ndarray:
    """(3,) pooled SD (m) of `points` (N, 3) about their (person, group) means: the square root
    of the summed squared deviations over the summed degrees of freedom (n - 1 per cell); NaN
    where no cell has two points."""
    return _pooled_sd(np.asarray(points, dtype=np.float64), _cells(people, groups))


def between_person_sd(
    points: np.ndarray, people: Sequence[Hashable], groups: Sequence[Hashable] | None = None
) -> np.ndarray:
    """(3,) SD (m) of the per-person mean of `points` (N, 3), for each group (start label)
    across the people who have points in it, pooled over groups like `within_person_sd`."""
    points = np.asarray(points, dtype=np.float64)
    g = [0] * len(people) if groups is None else list(groups)
    cells = _cells(people, g)
    means = _cell_means(points, cells)
    first = np.array([int(np.flatnonzero(cells == c)[0]) for c in range(len(means))], dtype=int)
    return _pooled_sd(means, _cells([0] * len(means), [g[i] for i in first]))


def endpoint_scatter(
    points: np.ndarray, targets: Sequence[int] | np.ndarray, n_targets: int
) -> np.ndarray:
    """(n_targets,) RMS distance (m) of each target's end `points` (N, 3) from their mean; NaN
    for a target with fewer than two reaches."""
    ends, labels = np.asarray(points, dtype=np.float64), np.asarray(targets)
    out = np.full(n_targets, math.nan)
    for k in range(n_targets):
        p = ends[labels == k]
        if len(p) >= 2:
            out[k] = float(np.sqrt(((p - p.mean(axis=0)) ** 2).sum(axis=1).mean()))
    return out


@dataclass(frozen=True)
class DatasetRealism:
    """The measures of one dataset (units in the names: s, fraction, m).

    Attributes:
        n_people, n_reaches: people and reaches measured.
        duration_s, peak_time_frac, straightness: means over reaches with bootstrap intervals
            (people as groups).
        per_reach: (N, 3) duration, peak time fraction and straightness of every reach.
        start_within_m, start_between_m: (3,) start SD per axis (x, y, z).
        start_within_ci_m, start_between_ci_m: (2, 3) their intervals (resampled people).
        endpoint_scatter_m: (K,) end-point scatter of every target (NaN: < 2 reaches).
    """

    n_people: int
    n_reaches: int
    duration_s: MeanCI
    peak_time_frac: MeanCI
    straightness: MeanCI
    per_reach: np.ndarray
    start_within_m: np.ndarray
    start_within_ci_m: np.ndarray
    start_between_m: np.ndarray
    start_between_ci_m: np.ndarray
    endpoint_scatter_m: np.ndarray


SpreadFn = Callable[[np.ndarray, Sequence[Hashable], Sequence[Hashable]], np.ndarray]


def people_interval(
    fn: SpreadFn,
    points: np.ndarray,
    people: Sequence[Hashable],
    groups: Sequence[Hashable],
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
    level: float = 0.95,
) -> np.ndarray:
    """(2, D) percentile interval of ``fn(points, people, groups)`` over `n_boot` resamplings of
    the people with replacement (a person drawn twice counts as two people); NaN where no
    replicate is finite or with fewer than two people."""
    names = list(dict.fromkeys(people))
    points = np.asarray(points, dtype=np.float64)
    if len(names) < 2:
        return np.full((2, points.shape[1]), math.nan)
    rows = {n: np.flatnonzero([p == n for p in people]) for n in names}
    rng = np.random.default_rng(seed)
    reps = []
    for _ in range(n_boot):
        pick = rng.integers(len(names), size=len(names))
        idx = np.concatenate([rows[names[i]] for i in pick])
        labels = np.concatenate([np.full(rows[names[i]].size, j) for j, i in enumerate(pick)])
        reps.append(fn(points[idx], labels.tolist(), [groups[i] for i in idx]))
    a = (1.0 - level) / 2.0
    with warnings.catch_warnings():  # an axis without a finite replicate is NaN, said above
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanquantile(np.array(reps), [a, 1.0 - a], axis=0)


def first_hand_points(ds: ReachDataset) -> tuple[np.ndarray, list[str]]:
    """(N, 3) the first finite hand point (m) of every reach that has one, and its person."""
    starts, people = [], []
    for tr in ds:
        ok = np.flatnonzero(np.all(np.isfinite(tr.hand), axis=1))
        if ok.size:
            starts.append(tr.hand[ok[0]])
            people.append(tr.subject)
    return np.array(starts).reshape(-1, 3), people


def _free_starts(ds: ReachDataset) -> np.ndarray:
    """(N,) True where a reach starts from a start position (not where the last one ended)."""
    chained = bool(ds.layout.sequences) and scene_rules(ds.layout).chained_starts
    return np.array([not (chained and tr.meta.get("step", 0) > 0) for tr in ds], dtype=bool)


def measure_dataset(
    ds: ReachDataset,
    *,
    cutoff_hz: float | None = CUTOFF_HZ,
    n_boot: int = N_BOOT,
    seed: int = 0,
) -> DatasetRealism:
    """Every measure of the module docstring on `ds`.

    Raises:
        ValueError: an empty dataset, or a reach that cannot be measured (the message names it).
    """
    if len(ds) == 0:
        raise ValueError("the dataset has no reaches to measure")
    rows = []
    for i, tr in enumerate(ds):
        try:
            rows.append(reach_measures(tr, cutoff_hz=cutoff_hz))
        except ValueError as exc:
            raise ValueError(f"reach {i} (subject {tr.subject!r}): {exc}") from exc
    people = [tr.subject for tr in ds]
    per_reach = np.array([[r.duration_s, r.peak_time_frac, r.straightness] for r in rows])
    free = _free_starts(ds)
    starts = np.array([r.start_m for r in rows])[free]
    s_people = [p for p, f in zip(people, free, strict=True) if f]
    s_groups = [int(s) for s in ds.starts[free]]
    kw = {"n_boot": n_boot, "seed": seed}
    return DatasetRealism(
        n_people=len(ds.subjects),
        n_reaches=len(ds),
        duration_s=bootstrap_ci(per_reach[:, 0], people, **kw),
        peak_time_frac=bootstrap_ci(per_reach[:, 1], people, **kw),
        straightness=bootstrap_ci(per_reach[:, 2], people, **kw),
        per_reach=per_reach,
        start_within_m=within_person_sd(starts, s_people, s_groups),
        start_within_ci_m=people_interval(within_person_sd, starts, s_people, s_groups, **kw),
        start_between_m=between_person_sd(starts, s_people, s_groups),
        start_between_ci_m=people_interval(between_person_sd, starts, s_people, s_groups, **kw),
        endpoint_scatter_m=endpoint_scatter(
            np.array([r.end_m for r in rows]), ds.targets, ds.layout.n_targets
        ),
    )
