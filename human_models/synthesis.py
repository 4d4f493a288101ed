"""Synthesized human reaches: minimum-jerk hand paths through a via point, Fitts'-law durations,
per-subject habits and places (drawn from a `human_models.population.Population`), jittered
starts and ends, lift arcs and whole task sequences.

The hand path of one reach is the minimum-jerk trajectory through one via point (Flash & Hogan,
"The coordination of arm movements", J. Neurosci. 1985): two quintic pieces, continuous up to the
fourth derivative at the via point, at rest at both ends. The via point bends the path sideways
(a per-subject habit) and lifts it over the table where the task carries an object. Durations
follow Fitts' law, MT = a + b·log2(2D/W) (Fitts 1954), scaled by a per-subject speed factor.
The body follows by inverse kinematics (`human_models.body`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from human_models.body import BodyModel, skeleton_from_hand
from human_models.body.vectors import rot_z
from human_models.data import ReachDataset, ReachTrajectory
from human_models.layouts import Layout, get_layout, scene_rules
from human_models.minimum_jerk import minimum_jerk, minimum_jerk_retarget, via_point_path
from human_models.population import Population, SubjectProfile, get_population, make_subjects
from human_models.prior import procedure_sample

__all__ = [
    "ACT_DWELL_S",
    "DURATION_JITTER_RANGE",
    "MIN_REACH_S",
    "START_HEIGHT_SD_M",
    "Population",
    "SubjectProfile",
    "Variability",
    "fitts_duration_s",
    "make_subjects",
    "minimum_jerk",
    "minimum_jerk_retarget",
    "sample_reach",
    "subject_place",
    "synthesize",
    "via_point_path",
]

# Fitts' law constants for reaching-to-grasp on a table. A = 0.40 s intercept and B = 0.20 s/bit
# put 30–90 cm reaches at ~1.0–1.4 s, as in PFT's recordings (first third of a reach < 500 ms,
# Pérez-D'Arpino & Shah 2015, Sec. V).
FITTS_A_S = 0.40
FITTS_B_S_PER_BIT = 0.20
#: Clip of a trial's movement-time jitter factor (1 + N(0, `Variability.duration_frac`)), our
#: choice: about ±3 SD of the default 10 %.
DURATION_JITTER_RANGE = (0.7, 1.4)
#: Shortest movement time (s) of a synthesized reach, our choice.
MIN_REACH_S = 0.35
#: SD (m) of a free start's height jitter around the rest start (`_reach_ends`), our choice.
START_HEIGHT_SD_M = 0.005


@dataclass(frozen=True)
class Variability:
    """Trial-to-trial variability of one subject (standard deviations unless said otherwise).

    Defaults were set so that PFT's early accuracy on `sort_bins` with `vicon120` lands near the
    paper's Table I (see README, "Realism check"): people do not repeat their start posture,
    speed or path exactly (PFT Sec. V-A: "the initial position of the hand and posture of the arm
    were not necessarily repeated across demonstrations").
    """

    duration_frac: float = 0.10  # movement-time jitter, fraction of MT
    lateral_frac: float = 0.02  # sideways bow jitter, fraction of distance
    arc_m: float = 0.02  # via-point height jitter
    via_time: float = 0.05  # via-point timing jitter
    base_m: float = 0.02  # where the person stands/sits
    end_frac: float = 1.0  # end-point spread inside the target area (1 = whole radius)
    # A recorded reach starts at motion onset: the first frame whose hand speed reaches this
    # fraction of the peak speed (the usual 5 % onset criterion of reaching studies).
    onset_speed_frac: float = 0.05


def fitts_duration_s(distance_m: float, width_m: float, speed_factor: float = 1.0) -> float:
    """Fitts' law movement time MT = a + b·log2(2D/W) (seconds), times the speed factor."""
    index_bits = math.log2(max(2.0 * distance_m / max(width_m, 1e-3), 1.0))
    return speed_factor * (FITTS_A_S + FITTS_B_S_PER_BIT * index_bits)


def _disc(rng: np.random.Generator, radius: float) -> np.ndarray:
    """A uniform point in a horizontal disc of `radius` (x, y, 0)."""
    r = radius * math.sqrt(rng.uniform())
    a = rng.uniform(0, 2 * math.pi)
    return np.array([r * math.cos(a), r * math.sin(a), 0.0])


def subject_place(
    layout: Layout, start: int, subject: SubjectProfile
) -> tuple[np.ndarray, np.ndarray]:
    """(3,) body base and (3,) rest start of the hand (m, world) of `subject` at `start`: the
    layout's base moved by the subject's ``base_offset_m`` (forward = +x, left = +y) and the
    layout's start carried along, turned by ``turn_rad`` about the base."""
    nominal = np.asarray(layout.human_bases[start], dtype=np.float64)
    base = nominal + np.array([*subject.base_offset_m, 0.0])
    rest = base + rot_z(subject.turn_rad) @ (layout.starts[start] - nominal)
    return base, rest


def _reach_ends(
    layout: Layout,
    rng: np.random.Generator,
    target: int,
    rest: np.ndarray,
    start_pos: np.ndarray | None,
    end_frac: float,
) -> tuple[np.ndarray, np.ndarray]:
    """(3,) hand start and end (m): the start jittered around the subject's `rest` start in the
    layout's start disc (and ±5 mm in height) unless given, the end in the target's area."""
    if start_pos is None:
        p0 = rest + _disc(rng, layout.start_radius_m)
        p0[2] += rng.normal(0.0, START_HEIGHT_SD_M)
    else:
        p0 = np.asarray(start_pos, dtype=np.float64).copy()
    p1 = layout.targets[target] + end_frac * _disc(rng, 0.8 * layout.target_radius_m[target])
    return p0, p1


def _via_point(
    layout: Layout,
    rng: np.random.Generator,
    p0: np.ndarray,
    p1: np.ndarray,
    subject: SubjectProfile,
    var: Variability,
) -> tuple[np.ndarray, float]:
    """The via point (3,) m, mid-way, bowed sideways (habit + trial jitter) and lifted (arc
    habit + the layout's lift), and its normalized time."""
    dist = float(np.linalg.norm(p1 - p0))
    via_s = float(np.clip(subject.via_time + rng.normal(0.0, var.via_time), 0.35, 0.65))
    mid = p0 + via_s * (p1 - p0)
    horiz = (p1 - p0) * np.array([1.0, 1.0, 0.0])
    n = np.linalg.norm(horiz)
    side = np.array([-horiz[1], horiz[0], 0.0]) / n if n > 1e-6 else np.zeros(3)
    bow = (subject.lateral_habit + rng.normal(0.0, var.lateral_frac)) * dist
    lift = layout.lift_height_m + subject.arc_habit_m + rng.normal(0.0, var.arc_m)
    return mid + bow * side + np.array([0.0, 0.0, max(lift, 0.0)]), via_s


def _hand_path(
    p0: np.ndarray,
    pv: np.ndarray,
    p1: np.ndarray,
    duration_s: float,
    via_s: float,
    rate: float,
    skew: float,
    onset_frac: float,
) -> tuple[np.ndarray, np.ndarray, float, float]:
    """(t (T,) s, hand (T, 3) m, reach duration s, via time s) of the time-warped via-point
    path, starting at motion onset when `onset_frac` > 0."""
    n_frames = max(round(duration_s * rate) + 1, 4)
    t = np.arange(n_frames) / rate
    duration = float(t[-1])
    # time warp of the profile (speed_skew): earlier peak, longer deceleration, still at rest and
    # with zero acceleration at both ends
    tau = t / duration
    warped = duration * (tau + skew * tau * (1.0 - tau))
    hand = via_point_path(p0, pv, p1, duration, via_s * duration, warped)
    via_time_s = via_s * duration
    if onset_frac > 0:
        speed = np.linalg.norm(np.diff(hand, axis=0), axis=1)
        onset = int(np.argmax(speed >= onset_frac * speed.max()))
        via_time_s -= float(t[onset])
        hand, t = hand[onset:], t[onset:] - t[onset]
        duration = float(t[-1])
    return t, hand, duration, via_time_s


def _dwell(
    t: np.ndarray, hand: np.ndarray, p1: np.ndarray, dwell_s: float, rate: float
) -> tuple[np.ndarray, np.ndarray]:
    """`t`, `hand` extended by the "act" at the target: `dwell_s` of small manipulation motions
    around `p1` (1 cm, ~2 Hz)."""
    n_dwell = round(dwell_s * rate)
    td = (np.arange(1, n_dwell + 1)) / rate
    wob = 0.01 * np.sin(2 * np.pi * 2.0 * td)[:, None] * np.array([0.3, 1.0, 0.5])
    wob *= np.sin(np.pi * td / td[-1])[:, None]
    return np.concatenate([t, t[-1] + td]), np.vstack([hand, p1 + wob])


def _checked_start(layout: Layout, rng: np.random.Generator, target: int, start: int | None) -> int:
    """The start index (drawn when None); an out-of-range target or start raises."""
    if not 0 <= target < layout.n_targets:
        raise ValueError(f"target {target} out of range for {layout.name!r} (K={layout.n_targets})")
    if start is None:
        start = int(rng.integers(layout.n_starts))
    if not 0 <= start < layout.n_starts:
        raise ValueError(f"start {start} out of range for {layout.name!r} (S={layout.n_starts})")
    return start


def _movement_time_s(
    layout: Layout,
    rng: np.random.Generator,
    target: int,
    p0: np.ndarray,
    p1: np.ndarray,
    subject: SubjectProfile,
    var: Variability,
) -> float:
    """The movement time (s) from `p0` to `p1`: Fitts' law for the target's width at the
    subject's speed, times the trial's jitter (clipped to `DURATION_JITTER_RANGE`), at least
    `MIN_REACH_S`."""
    dist = float(np.linalg.norm(p1 - p0))
    width = 2.0 * float(layout.target_radius_m[target])
    duration = fitts_duration_s(dist, width, subject.speed_factor)
    duration *= float(np.clip(1.0 + rng.normal(0.0, var.duration_frac), *DURATION_JITTER_RANGE))
    return max(duration, MIN_REACH_S)


def sample_reach(
    layout: Layout | str,
    rng: np.random.Generator,
    *,
    target: int,
    start: int | None = None,
    subject: SubjectProfile | None = None,
    rate_hz: float | None = None,
    start_pos: np.ndarray | None = None,
    variability: Variability | None = None,
    dwell_s: float = 0.0,
) -> ReachTrajectory:
    """One clean (noise-free) reach to `target`, with skeleton and arm angles.

    Args:
        target: target index.
        start: start index (default: drawn; free-start layouts label it -1).
        subject: the person (default: a 1.75 m subject without habits).
        rate_hz: sampling rate (default `layout.rate_hz`).
        start_pos: (3,) hand start in metres (overrides the layout's start, e.g. the previous
            reach's end in a sequence; such a reach has no motion onset to detect).
        dwell_s: time the hand stays at the target after arriving ("act"), with small motions.
    """
    layout = get_layout(layout)
    var = variability or Variability()
    subject = subject or SubjectProfile("s00")
    rate = float(rate_hz or layout.rate_hz)
    start = _checked_start(layout, rng, target, start)
    place, rest = subject_place(layout, start, subject)
    p0, p1 = _reach_ends(layout, rng, target, rest, start_pos, var.end_frac)
    duration = _movement_time_s(layout, rng, target, p0, p1, subject, var)
    pv, via_s = _via_point(layout, rng, p0, p1, subject, var)
    onset = var.onset_speed_frac * subject.onset_scale if start_pos is None else 0.0
    t, hand, duration, via_time_s = _hand_path(
        p0, pv, p1, duration, via_s, rate, subject.speed_skew, onset
    )
    if dwell_s > 0:
        t, hand = _dwell(t, hand, p1, dwell_s, rate)
    base = place + _disc(rng, var.base_m)
    body = BodyModel.from_height(subject.height_m, hand_side=subject.hand_side)
    motion = skeleton_from_hand(
        hand,
        body,
        base,
        posture=layout.posture,
        yaw_rad=subject.turn_rad,
        elbow_habit_rad=subject.elbow_habit_rad,
    )
    meta = {
        "source": "synth",
        "rate_hz": rate,
        "sensor": "none",
        "clean": True,
        "reach_duration_s": duration,
        "dwell_s": float(t[-1] - duration),
        "height_m": subject.height_m,
        "elbow_habit_rad": subject.elbow_habit_rad,
        "posture": layout.posture,
        "hand_side": subject.hand_side,
        "base": [float(v) for v in base],
        "yaw_rad": subject.turn_rad,
        "base_offset_m": [float(v) for v in subject.base_offset_m],
        "via": [float(v) for v in pv],
        "via_time_s": via_time_s,
    }
    return ReachTrajectory(
        t=t,
        hand=hand,
        joints=motion.joints,
        arm_angles=motion.arm_angles,
        target=target,
        start=-1 if layout.free_start else start,
        subject=subject.subject_id,
        layout=layout.name,
        meta=meta,
    )


#: Range (s) of the time the hand acts at each target of a continuous task (`chained_starts`).
ACT_DWELL_S = (0.4, 0.9)


def _profiles(
    subjects: int | Sequence[SubjectProfile],
    seq: np.random.SeedSequence,
    layout: Layout,
    population: Population,
) -> list[SubjectProfile]:
    """`subjects` synthetic profiles drawn from `population` with `seq`, or the given ones."""
    if isinstance(subjects, int):
        rng = np.random.default_rng(seq)
        return make_subjects(subjects, rng, hand_side=layout.hand_side, population=population)
    profiles = list(subjects)
    if not profiles:
        raise ValueError("subjects must not be empty")
    return profiles


def _plan(
    layout: Layout,
    n_per_class: int,
    n_sequences: int | None,
    p_follow: float,
    reach_seq: np.random.SeedSequence,
) -> list[dict]:
    """One entry per reach: target, start, and ``sequence``/``step`` (sequence layouts) or
    ``rep``."""
    plan: list[dict] = []
    if layout.sequences:
        steps = len(layout.procedure)
        n_seq = n_sequences or max(1, math.ceil(n_per_class * layout.n_targets / steps))
        plan_rng = np.random.default_rng(reach_seq.spawn(1)[0])
        for s in range(n_seq):
            for step, k in enumerate(procedure_sample(layout, plan_rng, p_follow)):
                plan.append({"target": k, "start": 0, "sequence": s, "step": step})
    else:
        for start in range(1 if layout.free_start else layout.n_starts):
            for k in range(layout.n_targets):
                for r in range(n_per_class):
                    plan.append({"target": k, "start": start, "rep": r})
    return plan


def _plan_reach(
    layout: Layout,
    item: dict,
    rng: np.random.Generator,
    subject: SubjectProfile,
    rate: float,
    prev_end: np.ndarray | None,
    variability: Variability | None,
) -> ReachTrajectory:
    """The clean reach of one `_plan` entry at `rate` (Hz); in a continuous task
    (`chained_starts`) it starts where the previous one ended (`prev_end`, m) and acts at
    the target for a drawn time (`ACT_DWELL_S`)."""
    start_pos, dwell = None, 0.0
    if layout.sequences and scene_rules(layout).chained_starts:
        start_pos = prev_end if item["step"] > 0 else None
        dwell = float(rng.uniform(*ACT_DWELL_S))
    tr = sample_reach(
        layout,
        rng,
        target=item["target"],
        start=item["start"],
        subject=subject,
        rate_hz=rate,
        start_pos=start_pos,
        variability=variability,
        dwell_s=dwell,
    )
    if layout.sequences:
        tr = tr.replace(meta={**tr.meta, "sequence": item["sequence"], "step": item["step"]})
    return tr


def synthesize(
    layout: Layout | str,
    n_per_class: int = 20,
    subjects: int | Sequence[SubjectProfile] = 4,
    sensor: str | None = None,
    seed: int = 0,
    *,
    rate_hz: float | None = None,
    variability: Variability | None = None,
    n_sequences: int | None = None,
    p_follow: float = 0.8,
    population: Population | float | str | None = None,
) -> ReachDataset:
    """Synthesize a dataset of reaches in `layout`.

    Args:
        n_per_class: reaches per motion class (start × target; per target for free starts).
        subjects: number of synthetic subjects (drawn from `seed`) or explicit profiles; reaches
            are spread over subjects in turn (per sequence in sequence layouts).
        sensor: a sensor preset applied to the observations (`human_models.sensors`), or None
            for clean truth at `rate_hz`.
        seed: everything is deterministic for a seed.
        rate_hz: clean sampling rate (default: the sensor's rate, else the layout's).
        n_sequences: for sequence layouts, how many task sequences (default: enough for about
            `n_per_class` reaches per target).
        p_follow: for sequence layouts, probability that the next target follows the procedure
            (`TaskPrior.from_procedure`).
        population: the people the subjects are drawn from (`human_models.population`): a
            `Population`, a spread scaling the default one (0 = identical people), a preset name
            or None (the default). Recorded in ``meta["population"]`` (None with explicit
            profiles), the drawn profiles in ``meta["subject_profiles"]``.
    """
    from human_models.sensors import apply_sensor, get_sensor

    layout = get_layout(layout)
    if n_per_class < 1:
        raise ValueError(f"n_per_class must be >= 1, got {n_per_class}")
    sensor_preset = None if sensor is None else get_sensor(sensor)
    rate = float(rate_hz or (sensor_preset.rate_hz if sensor_preset else layout.rate_hz))
    subj_seq, reach_seq = np.random.SeedSequence(seed).spawn(2)
    pop = get_population(population)
    profiles = _profiles(subjects, subj_seq, layout, pop)
    plan = _plan(layout, n_per_class, n_sequences, p_follow, reach_seq)
    children = reach_seq.spawn(len(plan) + 1)[1:]
    trajs: list[ReachTrajectory] = []
    prev_end: np.ndarray | None = None
    for i, (item, child) in enumerate(zip(plan, children, strict=True)):
        rng = np.random.default_rng(child)
        subject = profiles[(item["sequence"] if layout.sequences else i) % len(profiles)]
        tr = _plan_reach(layout, item, rng, subject, rate, prev_end, variability)
        prev_end = tr.hand[-1]
        if sensor_preset is not None:
            tr = apply_sensor(tr, sensor_preset, rng)
        trajs.append(tr)
    meta = {
        "source": "synth",
        "seed": int(seed),
        "sensor": sensor_preset.name if sensor_preset else "none",
        "rate_hz": rate,
        "n_per_class": int(n_per_class),
        "subjects": [p.subject_id for p in profiles],
        "population": pop.to_dict() if isinstance(subjects, int) else None,
        "subject_profiles": [p.to_dict() for p in profiles],
    }
    if layout.sequences:
        meta["p_follow"] = float(p_follow)
    return ReachDataset(trajs, layout, meta)
