"""The realism report: synthesized people beside recorded ones.

For each dataset (a synthesized scene, a recorded file, the synthesized population made to
match it) the report holds the kinematic measures of `human_models.realism` and every
predictor's drop in early accuracy from seen to unseen people:

- the people are dealt into ``folds`` groups (seeded); in each fold one group is held out (the
  unseen people) and each other person's reaches are split per motion class (``test_fraction``
  of them held out, at least one kept) into fitting and held-out reaches (the seen people's
  test);
- the predictor (its ``tiny`` preset) is fitted on the fitting reaches and streamed the seen and
  the unseen test reaches (`leaderboard.protocol.offline.evaluate_offline`);
- early accuracy of a reach is its mean correctness at 20/40/60/80 % of the reach by time
  (`leaderboard.protocol.offline.M4_FRACTIONS`), so its mean over reaches is the mean of M4;
- seen and unseen accuracies pool the folds; their intervals are bootstrap intervals with people
  as groups (`human_models.stats`), the drop's interval the percentile interval of the
  difference of the two bootstrap replicates.

The figure and the table are written by `leaderboard.publish.realism_plot`.
"""

from __future__ import annotations

import dataclasses
import inspect
import math
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from human_models.data import ReachDataset
from human_models.layouts import Layout, get_layout
from human_models.realism import DatasetRealism, measure_dataset
from human_models.stats import N_BOOT, MeanCI, bootstrap_ci, bootstrap_replicates
from leaderboard.protocol.offline import M4_FRACTIONS, OfflineResult, evaluate_offline

#: built-in predictors the report scores by default: the learned and reference predictors whose
#: ``tiny`` preset fits and scores a synthesized scene's folds in under a minute (HINT takes a few
#: minutes: ask for it with ``--predictors``; the oracle and the random guess are bounds)
DEFAULT_PREDICTORS: tuple[str, ...] = (
    "pft",
    "gmm",
    "medirl",
    "zero_velocity",
    "ltd_gcn",
    "constant_velocity",
    "nearest_direction",
)
#: fewest people a seen/unseen comparison needs (one to fit on, one held out)
MIN_PEOPLE = 2


@dataclass(frozen=True)
class PredictorDrop:
    """One predictor's early accuracy (%) on seen and unseen people of one dataset.

    Attributes:
        predictor: registry name.
        seen: held-out reaches of the people it was fitted on.
        unseen: reaches of the held-out people.
        drop: seen minus unseen, percentage points, with the interval of the difference.
        seconds: wall time of fitting and scoring every fold.
        error: why the predictor could not be scored on this dataset ("" when it was).
    """

    predictor: str
    seen: MeanCI
    unseen: MeanCI
    drop: MeanCI
    seconds: float = math.nan
    error: str = ""


@dataclass(frozen=True)
class RealismReport:
    """The report of one dataset.

    Attributes:
        label: what the data is (``synthesized``, ``recorded``...).
        layout: layout name.
        measures: the kinematic measures.
        drops: one entry per predictor.
        meta: provenance (file, seed, sensor, population spread...).
    """

    label: str
    layout: str
    measures: DatasetRealism
    drops: tuple[PredictorDrop, ...]
    meta: dict[str, Any]


def early_accuracy(result: OfflineResult) -> np.ndarray:
    """(N,) % early accuracy of every reach of `result`: its correctness at each of
    `M4_FRACTIONS` (by time, read off the curve grid), averaged."""
    rows = [[np.interp(f, result.grid, row) for f in M4_FRACTIONS] for row in result.curve_time]
    return 100.0 * np.asarray(rows, dtype=np.float64).reshape(-1, len(M4_FRACTIONS)).mean(axis=1)


def seen_unseen_folds(
    ds: ReachDataset, *, folds: int = 3, test_fraction: float = 0.3, seed: int = 0
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """(fit, seen test, unseen test) index arrays into `ds`, one triple per fold (module
    docstring); ``min(folds, people)`` folds, the seen people's reaches split by `_held_out`.

    Raises:
        ValueError: fewer than `MIN_PEOPLE` people, or `folds` < 2.
    """
    people = ds.subjects
    if len(people) < MIN_PEOPLE:
        raise ValueError(
            f"a seen/unseen comparison needs at least {MIN_PEOPLE} people, the data has "
            f"{len(people)} ({list(people)}); give each person's reaches their own subject id"
        )
    if folds < 2:
        raise ValueError(f"folds must be >= 2, got {folds}")
    rng = np.random.default_rng([seed, 0x5EE])
    order = [people[i] for i in rng.permutation(len(people))]
    groups = np.array_split(np.arange(len(order)), min(folds, len(order)))
    subj = np.array([tr.subject for tr in ds])
    classes = ds.motion_classes()
    out = []
    for f, group in enumerate(groups):
        unseen = np.isin(subj, [order[i] for i in group])
        held = np.zeros(len(ds), dtype=bool)
        split_rng = np.random.default_rng([seed, f])
        for person in sorted(set(subj[~unseen])):
            held |= _held_out(np.flatnonzero(subj == person), classes, test_fraction, split_rng)
        fit, seen = np.flatnonzero(~unseen & ~held), np.flatnonzero(held)
        out.append((fit, seen, np.flatnonzero(unseen)))
    return out


def _held_out(
    idx: np.ndarray, classes: np.ndarray, fraction: float, rng: np.random.Generator
) -> np.ndarray:
    """(N,) mask of one person's held-out reaches among `idx`: per motion class with two or
    more reaches ``round(fraction · n)`` of them (1 .. n-1), and `fraction` of the reaches of
    the classes the person reached once (at least one of all their reaches stays fitted)."""
    mask = np.zeros(classes.size, dtype=bool)
    single = []
    for c in np.unique(classes[idx]):
        members = idx[classes[idx] == c]
        if members.size == 1:
            single.append(int(members[0]))
            continue
        n = min(members.size - 1, max(1, round(fraction * members.size)))
        mask[rng.permutation(members)[:n]] = True
    if single:
        n = round(fraction * len(single))
        if len(single) == idx.size:  # nothing else of this person is fitted
            n = min(n, len(single) - 1)
        mask[rng.permutation(np.array(single))[:n]] = True
    return mask


def _difference(
    a: np.ndarray, ga: np.ndarray, b: np.ndarray, gb: np.ndarray, n_boot: int, seed: int
) -> MeanCI:
    """Mean of `a` minus mean of `b` with the 95 % percentile interval of the difference of
    their (independent) hierarchical bootstrap replicates."""
    ca, cb = bootstrap_ci(a, ga), bootstrap_ci(b, gb)
    diff = ca.mean - cb.mean
    if ca.n < 2 or cb.n < 2:
        return MeanCI(diff, diff, diff, min(ca.n, cb.n))
    reps = bootstrap_replicates(a, ga, n_boot=n_boot, seed=seed) - bootstrap_replicates(
        b, gb, n_boot=n_boot, seed=seed + 1
    )
    lo, hi = np.quantile(reps, [0.025, 0.975])
    return MeanCI(diff, float(lo), float(hi), min(ca.n, cb.n))


def _make(name: str) -> Any:
    import baselines

    cls = baselines.get(name)
    return baselines.make(name, preset="tiny" if "tiny" in cls.presets else None)


def _score_fold(
    name: str, ds: ReachDataset, fold: tuple[np.ndarray, ...]
) -> tuple[np.ndarray, ...]:
    """(seen accuracies, unseen accuracies) of predictor `name` fitted on the fold's reaches."""
    fit, seen, unseen = fold
    predictor = _make(name).fit(ds.subset(fit))
    return tuple(early_accuracy(evaluate_offline(predictor, ds.subset(i))) for i in (seen, unseen))


def predictor_drops(
    ds: ReachDataset,
    predictors: Sequence[str] = DEFAULT_PREDICTORS,
    *,
    folds: int = 3,
    test_fraction: float = 0.3,
    seed: int = 0,
    n_boot: int = N_BOOT,
    progress: bool = True,
    desc: str = "predictors",
) -> tuple[PredictorDrop, ...]:
    """Every predictor's seen→unseen drop on `ds` (module docstring). A predictor that raises
    while fitted or scored gets NaNs and the error's message."""
    from tqdm.auto import tqdm

    split = seen_unseen_folds(ds, folds=folds, test_fraction=test_fraction, seed=seed)
    subj = np.array([tr.subject for tr in ds])
    bar = tqdm(total=len(predictors) * len(split), desc=desc, disable=not progress)
    out = []
    for name in predictors:
        acc: dict[str, list[np.ndarray]] = {"seen": [], "unseen": [], "gs": [], "gu": []}
        error, t0 = "", time.perf_counter()
        for fold in split:
            try:
                s, u = _score_fold(name, ds, fold)
            except Exception as exc:  # a predictor that cannot take this data: reported
                error = f"{type(exc).__name__}: {exc}"
                bar.update(len(split) - len(acc["gs"]))
                break
            acc["seen"].append(s)
            acc["unseen"].append(u)
            acc["gs"].append(subj[fold[1]])
            acc["gu"].append(subj[fold[2]])
            bar.update(1)
        drop = _drop(name, acc, error, n_boot, seed)
        out.append(dataclasses.replace(drop, seconds=time.perf_counter() - t0))
    bar.close()
    return tuple(out)


def _drop(
    name: str, acc: Mapping[str, list[np.ndarray]], error: str, n_boot: int, seed: int
) -> PredictorDrop:
    if error:
        nan = MeanCI(math.nan, math.nan, math.nan, 0)
        return PredictorDrop(name, nan, nan, nan, error=error)
    s, gs, u, gu = (np.concatenate(acc[k]) for k in ("seen", "gs", "unseen", "gu"))
    kw = {"n_boot": n_boot, "seed": seed}
    return PredictorDrop(
        predictor=name,
        seen=bootstrap_ci(s, gs, **kw),
        unseen=bootstrap_ci(u, gu, **kw),
        drop=_difference(s, gs, u, gu, n_boot, seed),
    )


def _n_classes(layout: Layout) -> int:
    return layout.n_targets * (1 if layout.free_start else layout.n_starts)


def synthesize_scene(
    layout: Layout | str,
    *,
    n_per_class: int,
    subjects: int,
    sensor: str | None = None,
    seed: int = 0,
    population_spread: float | None = None,
    rate_hz: float | None = None,
) -> ReachDataset:
    """The synthesized reaches of `layout` as the report measures them: `sensor` (default the
    layout's own) applied; `population_spread` scales the between-person spread
    (`human_models.population.Population.spread`; None: the synthesis default)."""
    from human_models.synthesis import synthesize

    layout = get_layout(layout)
    sensor = layout.default_sensor if sensor is None else sensor
    kw: dict[str, Any] = {}
    if population_spread is not None:
        if "population" not in inspect.signature(synthesize).parameters:
            raise ValueError(
                "this synthesize() has no population= option; drop --population-spread"
            )
        kw["population"] = float(population_spread)
    return synthesize(
        layout,
        n_per_class=n_per_class,
        subjects=subjects,
        sensor=sensor,
        seed=seed,
        rate_hz=rate_hz if sensor == "none" else None,
        **kw,
    )


def synthesize_like(
    recorded: ReachDataset,
    *,
    sensor: str | None = None,
    seed: int = 0,
    population_spread: float | None = None,
) -> ReachDataset:
    """Synthesized reaches in `recorded`'s layout with as many people and about as many reaches
    (reaches per motion class: the recorded count over the layout's classes, at least 1); a
    clean synthesis is sampled at the recorded rate."""
    layout = recorded.layout
    n_per_class = max(1, round(len(recorded) / _n_classes(layout)))
    rate = float(np.median([tr.rate_hz for tr in recorded]))
    return synthesize_scene(
        layout,
        n_per_class=n_per_class,
        subjects=max(len(recorded.subjects), MIN_PEOPLE),
        sensor=sensor,
        seed=seed,
        population_spread=population_spread,
        rate_hz=rate,
    )


def report_dataset(
    label: str,
    ds: ReachDataset,
    predictors: Sequence[str] = DEFAULT_PREDICTORS,
    *,
    folds: int = 3,
    seed: int = 0,
    n_boot: int = N_BOOT,
    progress: bool = True,
    meta: Mapping[str, Any] | None = None,
) -> RealismReport:
    """The `RealismReport` of one dataset (measures, then the predictors' drops)."""
    measures = measure_dataset(ds, n_boot=n_boot, seed=seed)
    drops: tuple[PredictorDrop, ...] = ()
    if predictors:
        drops = predictor_drops(
            ds,
            predictors,
            folds=folds,
            seed=seed,
            n_boot=n_boot,
            progress=progress,
            desc=f"{label} {ds.layout.name}",
        )
    info = {"n_reaches": len(ds), "people": list(ds.subjects), **dict(ds.meta), **dict(meta or {})}
    return RealismReport(label, ds.layout.name, measures, drops, info)


def check_predictors(names: Iterable[str]) -> list[str]:
    """`names` as a list, each a registered predictor (imports none of them).

    Raises:
        ValueError: an unknown name (the message lists the known ones).
    """
    import baselines

    names = list(names)
    unknown = [n for n in names if n not in baselines.available()]
    if unknown:
        raise ValueError(f"unknown predictor(s) {unknown}; available: {baselines.available()}")
    return names
