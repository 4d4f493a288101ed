"""The people of each paper's experiments (`human_models.population`): the values the papers
state (PFT: one person; HINT: one man; MEDIRL: 10 participants, 8 men and 2 women, arm length
57.83 ± 2.5 cm; FST-Trans: nine people)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from human_models.body import BodyModel
from human_models.population import (
    PAPER_SUBJECTS,
    POPULATIONS,
    Population,
    SubjectProfile,
    get_population,
    make_subjects,
    parse_population,
)

PAPERS = ("pft", "hint", "medirl", "fst_trans")


def _draw(name: str, n: int, seed: int = 0) -> list[SubjectProfile]:
    return make_subjects(n, np.random.default_rng(seed), population=name)


def _shoulder_wrist_cm(height_m: float) -> float:
    """Upper arm + forearm (cm) of the body model of standing height `height_m` (m)."""
    body = BodyModel.from_height(height_m)
    return 100.0 * (body.upper_arm_m + body.forearm_m)


def test_every_paper_has_a_named_population_and_its_number_of_people():
    assert set(PAPERS) <= set(POPULATIONS)
    assert PAPER_SUBJECTS == {"pft": 1, "hint": 1, "medirl": 10, "fst_trans": 9}
    for name in PAPERS:
        assert get_population(name) is POPULATIONS[name]


def _habits(p: SubjectProfile) -> dict:
    d = p.to_dict()
    d.pop("subject_id")
    return d


def test_pft_is_one_person_every_draw_the_same():
    pop = POPULATIONS["pft"]
    assert pop.spread == 0.0
    people = _draw("pft", 20)
    assert all(_habits(p) == _habits(people[0]) for p in people)
    assert people[0].height_m == pytest.approx(0.5 * (1.756 + 1.628))  # the mean of both sexes
    assert people[0].speed_factor == 1.0 and people[0].base_offset_m == (0.0, 0.0)


def test_hint_is_one_man():
    pop = POPULATIONS["hint"]
    assert pop.spread == 0.0 and pop.female_fraction == 0.0
    people = _draw("hint", 20)
    assert all(_habits(p) == _habits(people[0]) for p in people)
    assert people[0].height_m == pytest.approx(pop.stature_male_m[0])


def test_medirl_arm_length_is_the_papers_over_many_draws():
    people = _draw("medirl", 4000)
    arm = np.array([_shoulder_wrist_cm(p.height_m) for p in people])
    assert arm.mean() == pytest.approx(57.83, abs=0.25)
    assert arm.std(ddof=1) == pytest.approx(2.5, abs=0.12)
    # the paper's own 10 people are a small sample: their SD stays near 2.5 cm too
    tens = arm[: 4000 // 10 * 10].reshape(-1, 10).std(axis=1, ddof=1)
    assert np.median(tens) == pytest.approx(2.5, abs=0.3)


def test_medirl_has_about_twenty_percent_women():
    pop = POPULATIONS["medirl"]
    assert pop.female_fraction == 0.2
    # without the within-sex stature spread each draw's height is its sex's mean
    (man, _), (woman, _) = pop.stature_male_m, pop.stature_female_m
    bare = dataclasses.replace(pop, stature_male_m=(man, 0.0), stature_female_m=(woman, 0.0))
    heights = np.array(
        [p.height_m for p in make_subjects(3000, np.random.default_rng(1), population=bare)]
    )
    women = np.isclose(heights, woman)
    assert np.isclose(heights[~women], man).all()
    assert women.mean() == pytest.approx(0.2, abs=0.025)


def test_medirl_and_fst_trans_keep_the_default_between_person_spreads():
    default = dataclasses.asdict(Population())
    for name, changed in (
        ("medirl", {"female_fraction", "stature_male_m", "stature_female_m"}),
        ("fst_trans", set()),
    ):
        d = dataclasses.asdict(POPULATIONS[name])
        assert {k for k in d if d[k] != default[k]} == changed


def test_parse_population_takes_a_name_or_a_spread():
    assert parse_population("medirl") is POPULATIONS["medirl"]
    assert parse_population("0.5") == Population(spread=0.5)
    with pytest.raises(ValueError, match="unknown population"):
        parse_population("nobody")
    with pytest.raises(ValueError, match="spread"):
        parse_population("-1")
