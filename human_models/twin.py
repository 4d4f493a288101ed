"""A twin of a recorded dataset: the same people, targets and reach counts, synthesized.

`make_twin` synthesizes, for every recorded reach, one reach to the same target by a synthetic
person standing in for the same recorded person (one `SubjectProfile` per recorded subject, drawn
from a `human_models.population.Population`), on the recording's own fitted layout, at its frame
rate, observed through a tracker model fitted to it (`fit_sensor`). Only the hand is kept, as in
the recordings (their ``joints`` are absent). Splitting the twin with a task's seed then holds
out the same people as splitting the recording, so a predictor's score on the twin and on the
recording can be put side by side (`leaderboard.protocol.twin`).

The tracker: the recording's rate, its dropout bursts (NaN runs), its outlier frames (rate and
size of the residuals far from the low-passed path), and white noise whose std reproduces the
recording's jitter, the RMS of the hand minus its low-passed path
(`human_models.realism.smooth`, 6 Hz), matched on the twin itself; the slow drift, which the
recording alone cannot show, is the base preset's (`TWIN_SENSORS`, our choice by tracker kind).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from human_models.data import ReachDataset, ReachTrajectory
from human_models.population import Population, get_population
from human_models.realism import smooth
from human_models.sensors import SensorPreset, apply_sensor, get_sensor
from human_models.synthesis import sample_reach

#: The base tracker preset of each registered dataset (our choice, by the tracker the card
#: names): Kinect skeleton tracking; marker motion capture for ROAG.
TWIN_SENSORS: dict[str, str] = {"kinect_intent": "kinect30", "roag": "vicon120"}
#: The white-noise std (m) of the probe twin `fit_sensor` measures the jitter's slope with.
_PROBE_NOISE_M = 0.005
#: Outlier frames: residual above this many times the median residual and at least this far
#: (m) from the low-passed path (our choice).
SPIKE_FACTOR, SPIKE_MIN_M = 8.0, 0.01


@dataclass(frozen=True)
class Twin:
    """A twin and how it was made.

    Attributes:
        dataset: the synthesized reaches (subjects and targets of the recording).
        sensor: the fitted tracker model applied to them.
        jitter_m: (recorded, twin) RMS hand jitter (m) about the 6 Hz low-passed path.
        population: the population the people were drawn from.
    """

    dataset: ReachDataset
    sensor: SensorPreset
    jitter_m: tuple[float, float]
    population: Population


def _residuals(ds: ReachDataset) -> np.ndarray:
    """(N, 3) hand minus its 6 Hz low-passed path (m) over runs of at least 8 finite frames."""
    out = [np.zeros((0, 3))]
    for tr in ds:
        ok = np.all(np.isfinite(tr.hand), axis=1)
        edges = np.flatnonzero(np.diff(np.r_[0, ok.astype(int), 0]))
        for a, b in zip(edges[::2], edges[1::2], strict=True):
            if b - a >= 8:
                out.append(tr.hand[a:b] - smooth(tr.t[a:b], tr.hand[a:b]))
    return np.concatenate(out)


def jitter_m(ds: ReachDataset) -> float:
    """RMS (m, over axes and frames) of the hand about its 6 Hz low-passed path (runs of at least
    8 finite frames; dropout frames are left out); outlier frames (`_spikes`) excluded."""
    r = _residuals(ds)
    norm = np.linalg.norm(r, axis=1)
    keep = r[norm <= _spike_threshold(norm)]
    return float(np.sqrt(np.mean(keep**2))) if keep.size else math.nan


def _spike_threshold(norm: np.ndarray) -> float:
    """A frame is an outlier when its residual exceeds this (m): `SPIKE_FACTOR` times the
    median residual, and at least `SPIKE_MIN_M`."""
    return max(SPIKE_MIN_M, SPIKE_FACTOR * float(np.median(norm))) if norm.size else SPIKE_MIN_M


def _spikes(ds: ReachDataset) -> tuple[float, float]:
    """(fraction of frames that are outliers, RMS per-axis outlier residual in m)."""
    r = _residuals(ds)
    norm = np.linalg.norm(r, axis=1)
    out = r[norm > _spike_threshold(norm)]
    if not len(out):
        return 0.0, 0.0
    return len(out) / len(r), float(np.sqrt(np.mean(out**2)))


def _dropouts(ds: ReachDataset) -> tuple[float, float]:
    """(probability that a frame starts a dropout burst, mean burst length in frames)."""
    starts, frames, lost = 0, 0, 0
    for tr in ds:
        bad = ~np.all(np.isfinite(tr.hand), axis=1)
        frames += bad.size
        lost += int(bad.sum())
        starts += int(np.sum(bad & ~np.r_[False, bad[:-1]]))
    if not starts:
        return 0.0, 1.0
    return starts / max(frames, 1), lost / starts


def clean_twin(ds: ReachDataset, population: Population, seed: int) -> ReachDataset:
    """One clean synthesized reach per recorded reach (same subject, same target), hand only,
    at the recording's rate, on its layout."""
    layout, rate = ds.layout, float(ds.layout.rate_hz)
    ss = np.random.SeedSequence([seed, 0x7E1])
    people_seq, reach_seq = ss.spawn(2)
    rng = np.random.default_rng(people_seq)
    people = {s: population.sample(rng, s, layout.hand_side) for s in ds.subjects}
    rngs = [np.random.default_rng(c) for c in reach_seq.spawn(len(ds))]
    trajs = []
    for tr, r in zip(ds, rngs, strict=True):
        start = tr.start if 0 <= tr.start < layout.n_starts else None
        syn = sample_reach(
            layout, r, target=tr.target, start=start, subject=people[tr.subject], rate_hz=rate
        )
        meta = {**syn.meta, "twin_of": ds.meta.get("dataset", layout.name)}
        trajs.append(syn.replace(joints=None, arm_angles=None, meta=meta))
    meta = {
        "source": "twin",
        "dataset": ds.meta.get("dataset", layout.name),
        "seed": int(seed),
        "rate_hz": rate,
        "population": population.to_dict(),
        "subject_profiles": [p.to_dict() for p in people.values()],
    }
    return ReachDataset(trajs, layout, meta)


def _observe(clean: ReachDataset, sensor: SensorPreset, seed: int) -> ReachDataset:
    """`clean` through `sensor` (one RNG per reach from ``[seed, 0x5E45]``)."""
    ss = np.random.SeedSequence([seed, 0x5E45])
    rngs = [np.random.default_rng(c) for c in ss.spawn(len(clean))]
    trajs: list[ReachTrajectory] = [
        apply_sensor(tr, sensor, r) for tr, r in zip(clean, rngs, strict=True)
    ]
    return ReachDataset(trajs, clean.layout, {**clean.meta, "sensor": sensor.name})


def fit_sensor(recorded: ReachDataset, clean: ReachDataset, base: str | SensorPreset) -> Twin:
    """The tracker model of `recorded` (module docstring) applied to its clean twin `clean`.

    The jitter grows as ``sqrt(j0² + (k·σ)²)`` with the white-noise std σ: j0 (σ = 0, the base
    preset's drift and outliers) and k (from a probe at `_PROBE_NOISE_M`) are measured on
    `clean`, and σ solves it for the recorded jitter (0 when j0 already exceeds it).
    """
    preset = get_sensor(base)
    rate = float(recorded.layout.rate_hz)
    drop, burst = _dropouts(recorded)
    spike_rate, spike_std = _spikes(recorded)
    model = dataclasses.replace(
        preset,
        name=f"{preset.name}-fitted",
        rate_hz=rate,
        dropout_rate=drop,
        dropout_mean_frames=max(burst, 1.0),
        spike_rate=spike_rate,
        spike_std_m=spike_std,
        description=f"{preset.description}; fitted to {recorded.meta.get('dataset', '?')}",
    )
    target = jitter_m(recorded)
    j0 = jitter_m(_observe(clean, dataclasses.replace(model, noise_std_m=0.0), 0))
    j1 = jitter_m(_observe(clean, dataclasses.replace(model, noise_std_m=_PROBE_NOISE_M), 0))
    k = math.sqrt(max(j1**2 - j0**2, 1e-18)) / _PROBE_NOISE_M
    sigma = math.sqrt(max(target**2 - j0**2, 0.0)) / k
    model = dataclasses.replace(model, noise_std_m=float(sigma))
    observed = _observe(clean, model, 1)
    pop = Population.from_dict(clean.meta["population"])
    return Twin(observed, model, (target, jitter_m(observed)), pop)


def make_twin(
    recorded: ReachDataset,
    *,
    base_sensor: str | SensorPreset,
    population: Population | float | str | None = None,
    seed: int = 0,
) -> Twin:
    """The twin of `recorded` (module docstring): people drawn from `population` (default: the
    default population) with `seed`, observed through the tracker fitted on `base_sensor`.

    Raises:
        ValueError: an empty recording, or a bad population or sensor name.
    """
    if len(recorded) == 0:
        raise ValueError("the recording has no reaches to make a twin of")
    clean = clean_twin(recorded, get_population(population), seed)
    return fit_sensor(recorded, clean, base_sensor)
