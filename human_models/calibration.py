"""Calibrating `human_models.population.Population` to recorded people.

`calibrate` chooses four of the population's between-person parameters so that synthesized
people show the statistics the realism report measures on the recordings
(`human_models.realism`), pooled over the datasets given (the registered ones:
``kinect_intent``, ``roag``):

- ``log_speed_sd``: the between-person SD of a person's mean log movement duration, each reach's
  duration taken relative to the median duration of its target (so where the targets are does
  not count), less the part the person's own trial-to-trial scatter explains;
- ``log_speed_mean``: the mean log ratio of the recorded movement durations to those of the
  dataset's twin whose people all have speed factor 1 (`human_models.twin`), target by target;
- ``base_offset_sd_m`` and ``turn_sd_rad`` (one scale for both): the between-person SD of the
  horizontal start position, against that of 2000 people drawn at the default spreads placed on
  the dataset's layout (`human_models.synthesis.subject_place`);
- ``lateral_habit_sd`` (and the via-point height's half-width, one scale for both): the mean
  straightness of the twin equal to the recording's, by bisection.

Each pooled value weights a dataset by its number of people. The tracker noise is not part of
the population: each twin fits its own (`human_models.twin.fit_sensor`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from human_models.data import ReachDataset
from human_models.population import Population
from human_models.realism import between_person_sd, first_hand_points, measure_dataset
from human_models.synthesis import subject_place

#: Bisection steps of the path-shape scale, and its range.
_BISECT_STEPS, _SCALE_RANGE = 7, (0.0, 6.0)
#: People drawn to measure a population's between-person start spread on a layout.
_N_DRAWN = 2000


@dataclass(frozen=True)
class Fitted:
    """One fitted parameter.

    Attributes:
        name: the `Population` field.
        value: the fitted value (a float, or a tuple for pair fields).
        default: the default population's value.
        statistic: what it was fitted to (plain text).
        recorded: the statistic per dataset, as measured on the recording.
    """

    name: str
    value: float | tuple[float, ...]
    default: float | tuple[float, ...]
    statistic: str
    recorded: dict[str, float]


def _durations(ds: ReachDataset) -> np.ndarray:
    """(N,) movement duration (s, onset to offset) of every reach."""
    return measure_dataset(ds, n_boot=1).per_reach[:, 0]


def _relative_log_durations(ds: ReachDataset) -> np.ndarray:
    """(N,) log duration less the log median duration of the reach's target."""
    logd = np.log(_durations(ds))
    out = np.empty_like(logd)
    for k in np.unique(ds.targets):
        sel = ds.targets == k
        out[sel] = logd[sel] - np.median(logd[sel])
    return out


def person_speed_sd(ds: ReachDataset) -> float:
    """Between-person SD of the mean relative log duration (module docstring), corrected for the
    scatter of a person's mean (within-person variance / reaches); 0 when that explains it."""
    rel = _relative_log_durations(ds)
    people = np.array([tr.subject for tr in ds])
    means, noise = [], []
    for p in np.unique(people):
        v = rel[people == p]
        means.append(v.mean())
        noise.append(v.var(ddof=1) / v.size if v.size > 1 else 0.0)
    if len(means) < 2:
        return math.nan
    return math.sqrt(max(float(np.var(means, ddof=1)) - float(np.mean(noise)), 0.0))


def speed_ratio(recorded: ReachDataset, twin: ReachDataset) -> float:
    """Mean over targets of the log ratio of median movement durations, recorded / twin."""
    rec, syn = np.log(_durations(recorded)), np.log(_durations(twin))
    ks = np.intersect1d(recorded.targets, twin.targets)
    return float(
        np.mean(
            [np.median(rec[recorded.targets == k]) - np.median(syn[twin.targets == k]) for k in ks]
        )
    )


def start_between_cm(ds: ReachDataset) -> float:
    """Horizontal between-person start SD (cm): the RMS of the x and y SDs of the per-person
    mean first hand point."""
    starts, people = first_hand_points(ds)
    sd = between_person_sd(starts, people)
    return 100.0 * float(np.sqrt(np.mean(sd[:2] ** 2)))


def drawn_start_between_cm(ds: ReachDataset, population: Population, seed: int = 0) -> float:
    """The same statistic for `_N_DRAWN` people of `population` on `ds`'s layout (their rest
    starts at the layout's first start), i.e. the population's own spread."""
    rng = np.random.default_rng(seed)
    layout = ds.layout
    rests = [
        subject_place(layout, 0, population.sample(rng, "p", layout.hand_side))[1]
        for _ in range(_N_DRAWN)
    ]
    return 100.0 * float(np.sqrt(np.mean(np.std(np.array(rests)[:, :2], axis=0, ddof=1) ** 2)))


def _pooled(values: dict[str, float], weights: dict[str, float]) -> float:
    keys = [k for k in values if math.isfinite(values[k])]
    w = np.array([weights[k] for k in keys], dtype=np.float64)
    return float(np.sum(w * np.array([values[k] for k in keys])) / w.sum())


def with_path_scale(pop: Population, scale: float, base: Population) -> Population:
    """`pop` with the path-shape spreads (sideways bow SD, via-height half-width) of `base`
    multiplied by `scale`."""
    mean, half = base.arc_habit_m
    return dataclasses.replace(
        pop, lateral_habit_sd=base.lateral_habit_sd * scale, arc_habit_m=(mean, half * scale)
    )


def with_place_scale(pop: Population, scale: float, base: Population) -> Population:
    """`pop` with where people sit and turn (`base`'s SDs) multiplied by `scale`."""
    fwd, lat = base.base_offset_sd_m
    return dataclasses.replace(
        pop, base_offset_sd_m=(fwd * scale, lat * scale), turn_sd_rad=base.turn_sd_rad * scale
    )


def _straightness(ds: ReachDataset) -> float:
    return float(np.mean(measure_dataset(ds, n_boot=1).per_reach[:, 2]))


def _fit_path_scale(
    data: dict[str, ReachDataset], pop: Population, base: Population, seed: int
) -> tuple[float, dict[str, float]]:
    """The path-shape scale whose twins' mean straightness matches the recordings' (people-
    weighted mean difference 0, bisection: straightness falls as the scale grows)."""
    from human_models.twin import clean_twin

    target = {k: _straightness(d) for k, d in data.items()}
    weights = {k: float(len(d.subjects)) for k, d in data.items()}
    lo, hi = _SCALE_RANGE
    for _ in range(_BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        trial = with_path_scale(pop, mid, base)
        diff = {k: _straightness(clean_twin(d, trial, seed)) - target[k] for k, d in data.items()}
        lo, hi = (mid, hi) if _pooled(diff, weights) > 0 else (lo, mid)
    return 0.5 * (lo + hi), target


def calibrate(
    data: dict[str, ReachDataset], *, base: Population | None = None, seed: int = 0
) -> tuple[Population, list[Fitted]]:
    """The population fitted to the recordings `data` (name -> dataset; module docstring), and
    what each value was fitted to.

    Raises:
        ValueError: no dataset, or one with fewer than two people.
    """
    from human_models.twin import clean_twin

    base = base or Population()
    if not data or any(len(d.subjects) < 2 for d in data.values()):
        raise ValueError("calibration needs recordings of at least two people each")
    weights = {k: float(len(d.subjects)) for k, d in data.items()}
    sources = ", ".join(data)
    speed_sd = {k: person_speed_sd(d) for k, d in data.items()}
    pop = dataclasses.replace(base, log_speed_sd=_pooled(speed_sd, weights))
    rec_place = {k: start_between_cm(d) for k, d in data.items()}
    drawn = {k: drawn_start_between_cm(d, base, seed) for k, d in data.items()}
    place = math.sqrt(_pooled({k: rec_place[k] ** 2 / drawn[k] ** 2 for k in data}, weights))
    pop = with_place_scale(pop, place, base)
    path, straight = _fit_path_scale(data, pop, base, seed)
    pop = with_path_scale(pop, path, base)
    at_mean = dataclasses.replace(pop, log_speed_sd=0.0)  # every twin person at speed factor 1
    ratio = {k: speed_ratio(d, clean_twin(d, at_mean, seed)) for k, d in data.items()}
    pop = dataclasses.replace(pop, log_speed_mean=_pooled(ratio, weights))
    fitted = [
        Fitted(
            "log_speed_sd",
            pop.log_speed_sd,
            base.log_speed_sd,
            f"between-person SD of mean relative log duration ({sources})",
            speed_sd,
        ),
        Fitted(
            "log_speed_mean",
            pop.log_speed_mean,
            base.log_speed_mean,
            f"log duration ratio recorded / twin per target ({sources})",
            ratio,
        ),
        Fitted(
            "base_offset_sd_m",
            pop.base_offset_sd_m,
            base.base_offset_sd_m,
            f"between-person horizontal start SD, cm ({sources}); scale {place:.2f}",
            rec_place,
        ),
        Fitted(
            "turn_sd_rad",
            pop.turn_sd_rad,
            base.turn_sd_rad,
            f"same scale as base_offset_sd_m ({sources})",
            rec_place,
        ),
        Fitted(
            "lateral_habit_sd",
            pop.lateral_habit_sd,
            base.lateral_habit_sd,
            f"mean straightness of the twin = recorded ({sources}); scale {path:.2f}",
            straight,
        ),
        Fitted(
            "arc_habit_m",
            pop.arc_habit_m,
            base.arc_habit_m,
            f"same scale as lateral_habit_sd (half-width) ({sources})",
            straight,
        ),
    ]
    return pop, fitted


def statistics(ds: ReachDataset) -> dict[str, float]:
    """The calibration's statistics of `ds`: mean movement duration (s), person speed SD (log),
    between-person horizontal start SD (cm), mean straightness."""
    return {
        "duration_s": float(np.mean(_durations(ds))),
        "person_speed_sd": person_speed_sd(ds),
        "start_between_cm": start_between_cm(ds),
        "straightness": _straightness(ds),
    }


def report(data: dict[str, ReachDataset], populations: dict[str, Population], seed: int = 0) -> str:
    """A Markdown table: each dataset's statistics, recorded and on its clean twin for every
    population of `populations` (label -> population)."""
    from human_models.twin import clean_twin

    lines = [
        "| dataset | people | duration s | person speed SD (log) | start between people cm "
        "| straightness |",
        "|---|---|---|---|---|---|",
    ]
    for name, ds in data.items():
        rows = [("recorded", ds)]
        rows += [(f"twin, {lab}", clean_twin(ds, p, seed)) for lab, p in populations.items()]
        for label, d in rows:
            s = statistics(d)
            lines.append(
                f"| {name} | {label} | {s['duration_s']:.2f} | {s['person_speed_sd']:.3f} "
                f"| {s['start_between_cm']:.1f} | {s['straightness']:.3f} |"
            )
    return "\n".join(lines)


def main() -> int:
    """Fit the population to the registered datasets (fetched) and print the fitted values
    and the statistics before (default population) and after (fitted; the shipped preset)."""
    from human_models.datasets import DATASETS, load_dataset
    from human_models.population import POPULATIONS

    data = {name: load_dataset(name) for name in DATASETS}
    pop, fitted = calibrate(data)
    print("| parameter | default | fitted | fitted to | per dataset |")
    print("|---|---|---|---|---|")
    for f in fitted:
        per = ", ".join(f"{k} {v:.3g}" for k, v in f.recorded.items())
        print(f"| `{f.name}` | {_fmt(f.default)} | {_fmt(f.value)} | {f.statistic} | {per} |")
    print()
    shipped = POPULATIONS["recorded"]
    print(report(data, {"default": Population(), "fitted": pop, "preset recorded": shipped}))
    return 0


def _fmt(value: float | tuple[float, ...]) -> str:
    if isinstance(value, tuple):
        return "(" + ", ".join(f"{v:.3g}" for v in value) + ")"
    return f"{value:.3g}"


if __name__ == "__main__":
    raise SystemExit(main())
