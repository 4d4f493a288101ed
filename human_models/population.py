"""Synthetic people: one person's habits (`SubjectProfile`) and the between-person distribution
they are drawn from (`Population`, `make_subjects`).

A `Population` holds, for every per-subject parameter, its mean and its between-person spread;
``spread`` scales every spread at once (0 = identical people, 1 = the spreads below, > 1 more
diverse). Draws use standard normal deviates scaled by ``spread``, so for one seed the subjects
of a larger spread are the same people, only further from the mean.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from human_models.body import HEIGHT_RANGE_M
from human_models.names import lookup

if TYPE_CHECKING:
    from human_models.body.model import HandSide


@dataclass(frozen=True)
class SubjectProfile:
    """One synthetic person's habits.

    Attributes:
        subject_id: identifier stored in `ReachTrajectory.subject`.
        height_m: standing height (segment lengths scale with it, `human_models.body`).
        speed_factor: multiplies Fitts' movement time (> 1 is slower).
        lateral_habit: sideways bow of the path, as a fraction of the reach distance (+ = left).
        arc_habit_m: extra height of the via point above the straight line.
        via_time: normalized time of the via point (0.5 = mid-reach).
        elbow_habit_rad: offset of the elbow swivel angle.
        speed_skew: time warp ``w(τ) = τ + a·τ(1 - τ)`` of the minimum-jerk profile; ``a = 0.3``
            puts the speed peak at 40 % of the movement time, with the longer deceleration of
            reach-to-grasp (peak velocity at about 35–45 % of movement time: MacKenzie et al.,
            "Three-dimensional movement trajectories in Fitts' task", 1987; Jeannerod 1984).
            0 is the symmetric profile of Flash & Hogan.
        hand_side: reaching hand.
        base_offset_m: (forward, left) offset (m) of where the person sits or stands from the
            layout's place, in the person's frame at the layout's heading; moves the body and
            the reach's rest start, never the targets.
        turn_rad: heading of the person about the vertical relative to the layout's (+ = turned
            to the left); turns the body and the rest start about the body's base.
        onset_scale: multiplies the motion-onset criterion (`Variability.onset_speed_frac`):
            > 1 starts the recorded reach later in its speed profile.
    """

    subject_id: str
    height_m: float = 1.75
    speed_factor: float = 1.0
    lateral_habit: float = 0.0
    arc_habit_m: float = 0.03
    via_time: float = 0.5
    elbow_habit_rad: float = 0.0
    speed_skew: float = 0.0
    hand_side: HandSide = "right"
    base_offset_m: tuple[float, float] = (0.0, 0.0)
    turn_rad: float = 0.0
    onset_scale: float = 1.0

    def __post_init__(self) -> None:
        offset = tuple(float(v) for v in self.base_offset_m)
        if len(offset) != 2 or not all(map(math.isfinite, offset)):
            raise ValueError(
                f"base_offset_m must be two finite numbers (forward, left) in m, got "
                f"{self.base_offset_m!r}"
            )
        object.__setattr__(self, "base_offset_m", offset)
        for name in ("speed_factor", "onset_scale"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {value!r}")

    def to_dict(self) -> dict[str, Any]:
        """The profile as a JSON-able dict (``SubjectProfile(**d)`` rebuilds it)."""
        d = asdict(self)
        d["base_offset_m"] = [float(v) for v in self.base_offset_m]
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SubjectProfile:
        """The profile of `to_dict`."""
        return cls(**d)


@dataclass(frozen=True)
class Population:
    """The between-person distribution of every `SubjectProfile` parameter.

    Spreads are standard deviations at ``spread = 1`` (uniform half-widths where said); every
    one is multiplied by ``spread``. Values are clipped to the given ranges so that extreme
    draws stay plausible and inside what `human_models.body` accepts.

    Attributes:
        spread: scale of every between-person spread (0 = identical people, 1 = the defaults,
            > 1 more diverse); ≥ 0.
        female_fraction: share of women (stature is drawn per sex).
        stature_male_m, stature_female_m: (mean, SD) standing height (m) of US Army personnel,
            ANSUR II (Gordon et al., "2012 Anthropometric Survey of U.S. Army Personnel", 2014:
            men 1756 ± 69 mm, women 1628 ± 64 mm). Segment lengths follow from stature by the
            ratios in `human_models.body.model` (Drillis & Contini 1966, via Winter 2009).
        stature_range_m: clip of the drawn stature.
        base_offset_sd_m: (forward, lateral) SD (m) of where the person sits or stands relative
            to the layout's place; moves the body and the rest start. Our choice: at 4 / 3 cm,
            six people's places span about 2–10 cm, the between-participant range of seated
            reaching recordings.
        base_offset_max_m: clip of each offset component (m).
        turn_sd_rad: SD of the person's heading (rad), our choice (≈ 4°; about 2 cm sideways at
            the rest start).
        log_speed_sd: SD of log speed factor (movement-time scale, log-normal), our choice:
            movement times of different people differ by ~15 % for the same reach.
        log_speed_mean: mean log speed factor (0: Fitts' law's movement times); not scaled by
            ``spread`` (it is where people are, not how much they differ).
        lateral_habit_sd: SD of the sideways path bow (fraction of the reach distance), our
            choice.
        arc_habit_m: (mean, uniform half-width) of the extra via-point height (m), our choice.
        via_time: (mean, SD) of the via point's normalized time, our choice.
        via_time_range: clip of the via time.
        elbow_habit_sd_rad: SD of the elbow swivel offset (rad), our choice (≈ 9°).
        speed_skew: (mean, SD) of the speed-profile skew, our choice: the mean puts the speed
            peak at ~38 % of the movement time (with the 5 % onset), inside the 35–45 % of
            reach-to-grasp (MacKenzie et al. 1987).
        speed_skew_range: clip of the skew; with `onset_scale_range` it keeps every person's
            peak at 35–50 % of the movement time (skew 0.32 with a 10 % onset: 35 %; skew 0
            with a 2.5 % onset: 48 %).
        log_onset_sd: SD of log `SubjectProfile.onset_scale`, our choice.
        onset_scale_range: clip of the onset scale (2.5–10 % of peak speed with the default
            5 % criterion).
    """

    spread: float = 1.0
    female_fraction: float = 0.5
    stature_male_m: tuple[float, float] = (1.756, 0.069)
    stature_female_m: tuple[float, float] = (1.628, 0.064)
    stature_range_m: tuple[float, float] = (1.45, 2.05)
    base_offset_sd_m: tuple[float, float] = (0.04, 0.03)
    base_offset_max_m: float = 0.15
    turn_sd_rad: float = 0.07
    log_speed_sd: float = 0.15
    log_speed_mean: float = 0.0
    lateral_habit_sd: float = 0.05
    arc_habit_m: tuple[float, float] = (0.04, 0.02)
    via_time: tuple[float, float] = (0.5, 0.04)
    via_time_range: tuple[float, float] = (0.4, 0.6)
    elbow_habit_sd_rad: float = 0.15
    speed_skew: tuple[float, float] = (0.25, 0.06)
    speed_skew_range: tuple[float, float] = (0.0, 0.32)
    log_onset_sd: float = 0.3
    onset_scale_range: tuple[float, float] = (0.5, 2.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.spread) and self.spread >= 0):
            raise ValueError(f"spread must be a finite number >= 0, got {self.spread!r}")
        if not 0.0 <= self.female_fraction <= 1.0:
            raise ValueError(f"female_fraction must be in [0, 1], got {self.female_fraction!r}")
        lo, hi = self.stature_range_m
        if not HEIGHT_RANGE_M[0] <= lo <= hi <= HEIGHT_RANGE_M[1]:
            raise ValueError(
                f"stature_range_m {self.stature_range_m} must lie inside {HEIGHT_RANGE_M} m"
            )

    def scaled(self, s: float) -> Population:
        """This population with every between-person spread multiplied by `s` (≥ 0)."""
        return replace(self, spread=self.spread * float(s))

    def to_dict(self) -> dict[str, Any]:
        """The population as a JSON-able dict (`Population.from_dict` rebuilds it)."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Population:
        """The population of `to_dict`."""
        fields: dict[str, Any] = {k: tuple(v) if isinstance(v, list) else v for k, v in d.items()}
        return cls(**fields)

    def sample(
        self, rng: np.random.Generator, subject_id: str, hand_side: HandSide
    ) -> SubjectProfile:
        """One person drawn from this population (always the same number of draws)."""
        s = self.spread
        z = rng.standard_normal(10)
        u = rng.uniform(-1.0, 1.0)
        female = rng.uniform() < self.female_fraction
        (m_mean, m_sd), (f_mean, f_sd) = self.stature_male_m, self.stature_female_m
        pooled = (1.0 - self.female_fraction) * m_mean + self.female_fraction * f_mean
        mean, sd = (f_mean, f_sd) if female else (m_mean, m_sd)
        height = pooled + s * (mean - pooled + sd * z[0])
        (sd_fwd, sd_left), cap = self.base_offset_sd_m, self.base_offset_max_m
        offset = (
            float(np.clip(s * sd_fwd * z[1], -cap, cap)),
            float(np.clip(s * sd_left * z[2], -cap, cap)),
        )
        via = self.via_time[0] + s * self.via_time[1] * z[5]
        skew = self.speed_skew[0] + s * self.speed_skew[1] * z[7]
        onset = math.exp(s * self.log_onset_sd * z[8])
        return SubjectProfile(
            subject_id=subject_id,
            height_m=float(np.clip(height, *self.stature_range_m)),
            speed_factor=float(np.exp(self.log_speed_mean + s * self.log_speed_sd * z[3])),
            lateral_habit=float(s * self.lateral_habit_sd * z[4]),
            arc_habit_m=float(max(self.arc_habit_m[0] + s * self.arc_habit_m[1] * u, 0.0)),
            via_time=float(np.clip(via, *self.via_time_range)),
            elbow_habit_rad=float(s * self.elbow_habit_sd_rad * z[6]),
            speed_skew=float(np.clip(skew, *self.speed_skew_range)),
            hand_side=hand_side,
            base_offset_m=offset,
            turn_rad=float(np.clip(s * self.turn_sd_rad * z[9], -0.5, 0.5)),
            onset_scale=float(np.clip(onset, *self.onset_scale_range)),
        )


#: The population fitted to the registered recordings (``kinect_intent``, ``roag``) by
#: `human_models.calibration.calibrate` (``python -m human_models.calibration``; values rounded;
#: docs/results_population.md): every other value is the default population's.
RECORDED_POPULATION = Population(
    log_speed_sd=0.10,  # fitted: between-person SD of mean log duration
    log_speed_mean=-0.16,  # fitted: recorded / twin durations (the files' rates are assumed)
    base_offset_sd_m=(0.070, 0.053),  # fitted: between-person start SD (1.75 x the defaults)
    turn_sd_rad=0.123,  # fitted with base_offset_sd_m (same scale)
    lateral_habit_sd=0.21,  # fitted: mean straightness of the twins (4.2 x the default)
    arc_habit_m=(0.04, 0.085),  # fitted with lateral_habit_sd (same scale of the half-width)
)

# -- the people of each paper's experiments ----------------------------------------------------
# A value a paper states carries its sentence; every other value is the default population's.

#: PFT (Pérez-D'Arpino & Shah 2015): one person, so every subject is the same (the mean person).
PFT_POPULATION = Population(
    # Sec. VI: "our current experimental procedure consists of recording the demonstrations from
    # the same person that executes the task"; Sec. V-A: "the right hand of the human operator",
    # "The subject stood 30 cm away" (one operator for the offline data too).
    spread=0.0,
    # sex not stated; our choice: the default 0.5 (stature = mean of the men's and women's).
)

#: HINT: one man.
HINT_POPULATION = Population(
    spread=0.0,  # Sec. 3: "The human subject was instructed to start ..." (one subject)
    female_fraction=0.0,  # Sec. 3: "... reach for the target being displayed ... in front of him"
)

#: MEDIRL (Mitra et al.): Sec. IV-A-1, "10 participants (8 males and 2 females) ... Their average
#: arm length was 57.83 cm (std: 2.5)". The arm length is read as shoulder -> wrist (upper arm +
#: forearm = 0.332 of stature, `human_models.body.model`): the one measure of the body model
#: for which 57.83 cm fits 8 men and 2 women of ANSUR II's statures (0.332 x 1.730 m = 57.4 cm;
#: shoulder -> palm centre would give 64.9 cm). "7 being right-handed and 3 left-handed": not
#: modelled (the layout's starts are for one hand; every person reaches with it).
MEDIRL_POPULATION = Population(
    female_fraction=0.2,  # "8 males and 2 females"
    # ANSUR II means + 1.2 cm, SDs x 0.81: the pooled stature is 1.742 m +- 7.53 cm, i.e. a
    # shoulder -> wrist length of 57.83 cm +- 2.5 cm (between-sex difference kept at 12.8 cm).
    stature_male_m=(1.768, 0.056),
    stature_female_m=(1.640, 0.052),
)

#: FST-Trans: Sec. 4.1, "The following assembly actions are performed by nine different people";
#: nothing else about them is stated, so the default (published) spreads, our choice.
FST_TRANS_POPULATION = Population()

#: How many people each paper's experiments had (the papers' sentences are at the presets).
PAPER_SUBJECTS: dict[str, int] = {"pft": 1, "hint": 1, "medirl": 10, "fst_trans": 9}

#: Named populations: identical people, the published spreads, twice as diverse, the spreads
#: fitted to the recordings, and the people of each paper (`PAPER_SUBJECTS` gives how many).
POPULATIONS: dict[str, Population] = {
    "identical": Population(spread=0.0),
    "published": Population(),
    "diverse": Population(spread=2.0),
    "recorded": RECORDED_POPULATION,
    "pft": PFT_POPULATION,
    "hint": HINT_POPULATION,
    "medirl": MEDIRL_POPULATION,
    "fst_trans": FST_TRANS_POPULATION,
}


def get_population(population: Population | float | str | None) -> Population:
    """A `Population` from itself, a spread (float, scaling the defaults), a name in
    `POPULATIONS`, or None (the default population).

    Raises:
        ValueError: an unknown name or a negative spread.
    """
    if population is None:
        return Population()
    if isinstance(population, (int, float)) and not isinstance(population, bool):
        return Population(spread=float(population))
    return lookup(POPULATIONS, population, Population, "population")


def parse_population(text: str) -> Population:
    """The population of a command-line value: a name in `POPULATIONS` or a spread (a number
    scaling the default spreads).

    Raises:
        ValueError: an unknown name or a negative spread.
    """
    try:
        spread = float(text)
    except ValueError:
        return get_population(text)
    return get_population(spread)


def make_subjects(
    n: int,
    rng: np.random.Generator,
    *,
    hand_side: HandSide = "right",
    population: Population | float | str | None = None,
) -> list[SubjectProfile]:
    """`n` synthetic subjects (ids ``s00``, ``s01``, …) drawn from `population` with `rng`.

    Raises:
        ValueError: ``n < 1`` or a bad `population` (see `get_population`).
    """
    if n < 1:
        raise ValueError(f"need at least one subject, got {n}")
    pop = get_population(population)
    return [pop.sample(rng, f"s{i:02d}", hand_side) for i in range(n)]
