"""Synthetic populations: people differ where they sit or stand, in stature, speed and habits."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import human_models as hm
from human_models.population import (
    POPULATIONS,
    Population,
    SubjectProfile,
    get_population,
    make_subjects,
)
from human_models.synthesis import Variability, sample_reach, subject_place, synthesize


def _start_spreads(ds: hm.ReachDataset) -> tuple[np.ndarray, np.ndarray]:
    """(between, within) subject SD (m, per axis) of the start position, RMS over starts."""
    between, within = [], []
    for start in sorted({tr.start for tr in ds}):
        per = {}
        for tr in ds:
            if tr.start == start:
                per.setdefault(tr.subject, []).append(tr.hand[0])
        means = np.array([np.nanmean(v, axis=0) for v in per.values()])
        between.append(np.nanvar(means, axis=0, ddof=1))
        within += [np.nanvar(v, axis=0, ddof=1) for v in per.values()]
    return np.sqrt(np.mean(between, axis=0)), np.sqrt(np.mean(within, axis=0))


def _profile_fields(p: SubjectProfile) -> dict:
    d = p.to_dict()
    d.pop("subject_id")
    return d


@pytest.mark.parametrize(("name", "seed"), [("sort_bins", 0), ("handover", 1), ("grid_2x2", 2)])
def test_default_people_differ_by_published_centimetres(name, seed):
    """Between-subject SD of the mean start: 2–10 cm (seated/standing reach recordings) on the
    most varied horizontal axis, and larger than the within-subject spread there."""
    ds = synthesize(name, n_per_class=8, subjects=6, sensor="kinect30", seed=seed)
    between, within = _start_spreads(ds)
    axis = int(np.argmax(between[:2]))
    assert 0.02 <= between[axis] <= 0.10, between
    assert between[axis] > within[axis], (between, within)
    assert np.all(between[:2] > 0.01)


def test_zero_spread_gives_identical_people():
    people = make_subjects(5, np.random.default_rng(3), population=0.0)
    assert len({p.subject_id for p in people}) == 5
    first = _profile_fields(people[0])
    assert all(_profile_fields(p) == first for p in people)
    assert first["base_offset_m"] == [0.0, 0.0] and first["turn_rad"] == 0.0
    # the pooled mean stature of the two sexes (ANSUR II means)
    pop = Population()
    assert first["height_m"] == pytest.approx(
        0.5 * pop.stature_male_m[0] + 0.5 * pop.stature_female_m[0]
    )
    ds = synthesize("grid_2x2", n_per_class=3, subjects=3, population="identical", seed=0)
    assert ds.meta["population"]["spread"] == 0.0


def test_larger_spread_gives_larger_between_subject_spread():
    spreads = [0.0, 0.5, 1.0, 2.0]
    between = []
    for s in spreads:
        ds = synthesize("grid_2x2", n_per_class=4, subjects=6, seed=5, population=s)
        between.append(np.linalg.norm(_start_spreads(ds)[0][:2]))
        people = make_subjects(6, np.random.default_rng(5), population=Population().scaled(s))
        offsets = np.array([p.base_offset_m for p in people])
        # the same people, only further from the mean: offsets scale exactly with the spread
        ref = make_subjects(6, np.random.default_rng(5), population=1.0)
        assert np.allclose(offsets, s * np.array([p.base_offset_m for p in ref]), atol=1e-15)
    assert np.all(np.diff(between) > 0), between


def test_stature_matches_the_two_sex_mixture():
    """Heights agree with the mixture of the ANSUR II male and female normals."""
    pop = Population()
    heights = np.array([p.height_m for p in make_subjects(6000, np.random.default_rng(0))])
    (mm, ms), (fm, fs) = pop.stature_male_m, pop.stature_female_m
    mean = 0.5 * (mm + fm)
    sd = np.sqrt(0.5 * (ms**2 + fs**2) + 0.25 * (mm - fm) ** 2)
    assert heights.mean() == pytest.approx(mean, abs=3 * sd / np.sqrt(heights.size))
    assert heights.std() == pytest.approx(sd, rel=0.05)
    speeds = np.log([p.speed_factor for p in make_subjects(4000, np.random.default_rng(1))])
    assert speeds.std() == pytest.approx(pop.log_speed_sd, rel=0.05)  # log-normal speed


def test_population_and_profiles_round_trip_through_save_and_load(tmp_path):
    pop = Population(spread=1.5, female_fraction=0.3)
    ds = synthesize("sort_bins", n_per_class=2, subjects=3, seed=4, population=pop)
    path = tmp_path / "ds.npz"
    ds.save(path)
    back = hm.ReachDataset.load(path)
    assert back.equals(ds)
    assert Population.from_dict(back.meta["population"]) == pop
    profiles = [SubjectProfile.from_dict(d) for d in back.meta["subject_profiles"]]
    assert profiles == make_subjects(
        3, np.random.default_rng(np.random.SeedSequence(4).spawn(2)[0]), population=pop
    )
    explicit = synthesize("sort_bins", n_per_class=1, subjects=profiles[:1], seed=4)
    assert explicit.meta["population"] is None
    assert explicit.meta["subject_profiles"] == [profiles[0].to_dict()]


def test_offset_moves_body_and_start_but_not_the_target():
    """Same draws, one subject 5 cm back and 3 cm right: the start, the base and the whole body
    at rest shift by exactly the offset; the end (in the target) does not move."""
    lay = hm.get_layout("sort_bins")
    var = Variability(onset_speed_frac=0.0, base_m=0.0)
    here = SubjectProfile("a")
    there = dataclasses.replace(here, subject_id="b", base_offset_m=(-0.05, -0.03))
    a, b = (
        sample_reach(lay, np.random.default_rng(9), target=2, start=1, subject=p, variability=var)
        for p in (here, there)
    )
    shift = np.array([-0.05, -0.03, 0.0])
    assert np.allclose(b.hand[0] - a.hand[0], shift, atol=1e-12)
    assert np.allclose(np.array(b.meta["base"]) - a.meta["base"], shift, atol=1e-12)
    assert np.allclose(b.joints[0] - a.joints[0], shift, atol=1e-9)
    assert np.allclose(b.hand[-1], a.hand[-1], atol=1e-12)
    # a turn carries the start about the base: same distance from it, rotated by the turn
    turned = dataclasses.replace(here, subject_id="c", turn_rad=0.2)
    c = sample_reach(
        lay, np.random.default_rng(9), target=2, start=1, subject=turned, variability=var
    )
    base = np.asarray(lay.human_bases[1])
    _, rest_a = subject_place(lay, 1, here)
    _, rest_c = subject_place(lay, 1, turned)
    ra, rc = (rest_a - base)[:2], (rest_c - base)[:2]
    assert np.linalg.norm(rc) == pytest.approx(np.linalg.norm(ra), abs=1e-12)
    angle = np.arctan2(rc[1], rc[0]) - np.arctan2(ra[1], ra[0])
    assert angle == pytest.approx(0.2, abs=1e-9)
    assert np.allclose(c.hand[0] - rest_c, a.hand[0] - rest_a, atol=1e-12)  # same jitter
    assert np.allclose(c.hand[-1], a.hand[-1], atol=1e-12)
    _, rest = subject_place(lay, 1, there)
    assert np.allclose(rest, lay.starts[1] + shift, atol=1e-12)


@pytest.mark.parametrize(
    ("spread", "bump", "middle"), [(1.0, 0.01, (0.35, 0.50)), (2.0, 0.05, (0.30, 0.55))]
)
def test_speed_profiles_stay_bell_shaped(spread, bump, middle):
    """One bell per reach (a second bump at most 1 % of the peak speed; 5 % at twice the spread,
    where strongly bowed paths begin to show their via point); the pooled peak at 35–50 % of the
    movement time, as in reach-to-grasp (MacKenzie et al. 1987), the middle half of the people
    there too (wider at twice the spread), nobody outside 28–60 %."""
    ds = synthesize("sort_bins", n_per_class=6, subjects=8, seed=3, population=spread)
    fracs: dict[str, list[float]] = {}
    for tr in ds:
        v = np.linalg.norm(np.diff(tr.hand, axis=0), axis=1)
        k = int(np.argmax(v))
        # no dip before the peak and no second bump after it above `bump` of the peak speed
        assert np.max(np.maximum.accumulate(v[: k + 1]) - v[: k + 1]) <= bump * v[k]
        assert np.max(v[k:] - np.minimum.accumulate(v[k:])) <= bump * v[k]
        fracs.setdefault(tr.subject, []).append(tr.t[k] / tr.duration_s)
    medians = np.array([np.median(f) for f in fracs.values()])
    assert 0.35 <= np.median(np.concatenate(list(fracs.values()))) <= 0.50
    lo, hi = np.percentile(medians, [25, 75])
    assert middle[0] <= lo and hi <= middle[1], medians
    assert 0.28 <= medians.min() and medians.max() <= 0.60, medians


def test_synthesis_is_deterministic_per_seed_with_a_population():
    a = synthesize("handover", n_per_class=2, subjects=3, seed=7, population=1.3)
    b = synthesize("handover", n_per_class=2, subjects=3, seed=7, population=1.3)
    c = synthesize("handover", n_per_class=2, subjects=3, seed=8, population=1.3)
    assert a.equals(b)
    assert a.meta["subject_profiles"] != c.meta["subject_profiles"]


def test_bad_populations_are_rejected_with_the_fix():
    with pytest.raises(ValueError, match="spread must be a finite number >= 0"):
        get_population(-1.0)
    with pytest.raises(ValueError, match=r"unknown population 'crowd'.*identical"):
        synthesize("grid_2x2", n_per_class=1, population="crowd")
    with pytest.raises(ValueError, match="female_fraction"):
        Population(female_fraction=1.5)
    with pytest.raises(ValueError, match="base_offset_m must be two finite numbers"):
        SubjectProfile("x", base_offset_m=(0.1,))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="speed_factor must be"):
        SubjectProfile("x", speed_factor=0.0)
    assert get_population("diverse") is POPULATIONS["diverse"]
    assert Population().scaled(2.0) == POPULATIONS["diverse"]


# -- calibration to recordings -------------------------------------------------------------------


def _recording(pop: Population, people: int = 10, per_target: int = 3) -> hm.ReachDataset:
    """A stand-in 'recording' of `people` drawn from `pop` on the handover layout, hand only."""
    ds = synthesize("handover", per_target * people, people, None, seed=5, population=pop)
    trajs = [tr.replace(joints=None, arm_angles=None) for tr in ds]
    return hm.ReachDataset(trajs, ds.layout, {**ds.meta, "dataset": "stand-in"})


def test_log_speed_mean_moves_every_person_and_defaults_to_nothing():
    rng = np.random.default_rng(0)
    slow = Population(log_speed_mean=0.4)
    base = [p.speed_factor for p in make_subjects(50, np.random.default_rng(0))]
    moved = [slow.sample(rng, f"s{i}", "right").speed_factor for i in range(50)]
    np.testing.assert_allclose(moved, np.exp(0.4) * np.array(base), rtol=1e-12)
    assert Population().log_speed_mean == 0.0
    again = Population.from_dict({k: v for k, v in slow.to_dict().items()})
    assert again == slow


def test_calibration_recovers_a_known_population():
    """People drawn with known spreads: the fit finds them back (with 10 people's sampling
    error), and a population fitted to default people stays near the defaults."""
    from human_models.calibration import calibrate, with_path_scale, with_place_scale

    base = Population()
    truth = with_place_scale(with_path_scale(base, 3.0, base), 2.5, base)
    truth = dataclasses.replace(truth, log_speed_sd=0.35, log_speed_mean=0.0)
    rec = _recording(truth)
    fitted, rows = calibrate({"stand-in": rec})
    assert fitted.log_speed_sd == pytest.approx(0.35, rel=0.4)
    assert fitted.base_offset_sd_m[0] / base.base_offset_sd_m[0] == pytest.approx(2.5, rel=0.4)
    assert fitted.lateral_habit_sd / base.lateral_habit_sd == pytest.approx(3.0, rel=0.4)
    drawn = np.mean([np.log(p["speed_factor"]) for p in rec.meta["subject_profiles"]])
    assert fitted.log_speed_mean == pytest.approx(drawn, abs=0.1)  # these people's mean
    assert {r.name for r in rows} >= {"log_speed_sd", "base_offset_sd_m", "lateral_habit_sd"}
    with pytest.raises(ValueError, match="at least two people"):
        calibrate({"one": _recording(truth, people=1)})


def test_the_recorded_preset_differs_from_the_default_only_where_fitted():
    from human_models.population import RECORDED_POPULATION

    assert get_population("recorded") is RECORDED_POPULATION
    fitted = {
        "log_speed_sd",
        "log_speed_mean",
        "base_offset_sd_m",
        "turn_sd_rad",
        "lateral_habit_sd",
        "arc_habit_m",
    }
    default, preset = Population().to_dict(), RECORDED_POPULATION.to_dict()
    assert {k for k in default if default[k] != preset[k]} == fitted
    ds = synthesize("handover", 2, 2, None, seed=0, population="recorded")
    assert ds.meta["population"] == RECORDED_POPULATION.to_dict()
