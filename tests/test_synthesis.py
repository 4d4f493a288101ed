"""Synthesized reaches: minimum-jerk kinematics, Fitts' law, habits, overlap, sequences."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import human_models as hm
from human_models.body import BodyModel
from human_models.synthesis import (
    SubjectProfile,
    Variability,
    fitts_duration_s,
    minimum_jerk,
    minimum_jerk_retarget,
    sample_reach,
    subject_place,
    synthesize,
    via_point_path,
)

HAND_R = hm.JOINT_NAMES.index("hand_r")


def _speed(tr):
    return np.linalg.norm(np.diff(tr.hand, axis=0), axis=1) / np.diff(tr.t)


def test_minimum_jerk_closed_form():
    s = np.linspace(0, 1, 11)
    p = minimum_jerk(np.zeros(1), np.ones(1), s)[:, 0]
    assert np.allclose(p, 10 * s**3 - 15 * s**4 + 6 * s**5)


def test_via_point_path_without_detour_is_minimum_jerk():
    p0, p1 = np.zeros(3), np.array([0.4, -0.1, 0.05])
    t = np.linspace(0, 1.0, 121)
    via = minimum_jerk(p0, p1, np.array([0.5]))[0]
    assert np.allclose(
        via_point_path(p0, via, p1, 1.0, 0.5, t), minimum_jerk(p0, p1, t), atol=1e-12
    )


def test_via_point_path_is_smooth_and_passes_the_via_point():
    p0, pv, p1 = np.zeros(3), np.array([0.2, 0.1, 0.1]), np.array([0.4, 0.0, 0.0])
    t = np.linspace(0, 1.0, 2001)
    path = via_point_path(p0, pv, p1, 1.0, 0.45, t)
    assert np.allclose(path[0], p0) and np.allclose(path[-1], p1)
    i = np.argmin(np.abs(t - 0.45))
    assert np.allclose(path[i], pv, atol=1e-3)
    acc = np.diff(path, 2, axis=0) / (t[1] - t[0]) ** 2
    assert np.max(np.abs(np.diff(acc, axis=0))) < 0.05  # no jumps in acceleration


def test_symmetric_profile_peaks_at_mid_reach():
    """Without habits the speed is Flash & Hogan's symmetric bell, peaking at mid-reach."""
    lay = hm.get_layout("grid_2x2")
    plain = SubjectProfile("plain", lateral_habit=0.0, arc_habit_m=0.0, speed_skew=0.0)
    var = Variability(onset_speed_frac=0.0, lateral_frac=0.0, arc_m=0.0, via_time=0.0)
    tr = sample_reach(lay, np.random.default_rng(0), target=2, subject=plain, variability=var)
    v = _speed(tr)
    frac = tr.t[int(np.argmax(v))] / tr.duration_s
    assert abs(frac - 0.5) < 0.03
    assert np.allclose(v, v[::-1], rtol=0.05, atol=0.02 * v.max())  # symmetric


@pytest.mark.parametrize("name", ["sort_bins", "grid_2x2", "handover"])
def test_clean_speed_is_bell_shaped_with_peak_near_mid_reach(name):
    """Synthesized reaches: one bell, peaking a little before mid-reach as reach-to-grasp does
    (35–45 % of the movement time, MacKenzie et al. 1987), starting at motion onset."""
    ds = synthesize(name, n_per_class=3, subjects=2, seed=1)
    fracs = []
    for tr in ds:
        v = _speed(tr)
        k = int(np.argmax(v))
        fracs.append(tr.t[k] / tr.duration_s)
        # unimodal: rises before the peak and falls after it (allow float noise)
        assert np.all(np.diff(v[: k + 1]) > -1e-9) and np.all(np.diff(v[k:]) < 1e-9)
        assert v[0] < 0.25 * v[k] and v[-1] < 0.1 * v[k]  # onset: 5 % of peak (30 Hz: coarse)
    assert 0.22 < min(fracs) and max(fracs) < 0.6
    assert 0.3 < float(np.median(fracs)) < 0.5


def test_fitts_law_durations():
    assert fitts_duration_s(0.6, 0.08) > fitts_duration_s(0.3, 0.08)
    assert fitts_duration_s(0.3, 0.04) > fitts_duration_s(0.3, 0.08)
    assert np.isclose(fitts_duration_s(0.3, 0.08, 1.5), 1.5 * fitts_duration_s(0.3, 0.08))
    lay = hm.get_layout("sort_bins")
    near = [sample_reach(lay, np.random.default_rng(i), target=0, start=0) for i in range(8)]
    far = [sample_reach(lay, np.random.default_rng(i), target=3, start=0) for i in range(8)]
    assert np.mean([r.duration_s for r in far]) > np.mean([r.duration_s for r in near]) + 0.1


def test_subject_speed_factor_slows_reaches():
    lay = hm.get_layout("grid_2x2")
    slow = SubjectProfile("slow", speed_factor=1.4)
    fast = SubjectProfile("fast", speed_factor=0.8)
    a = sample_reach(lay, np.random.default_rng(0), target=1, subject=slow)
    b = sample_reach(lay, np.random.default_rng(0), target=1, subject=fast)
    assert a.duration_s > 1.5 * b.duration_s


def test_skeleton_hand_joint_is_the_hand_path_and_lengths_are_constant():
    ds = synthesize("assembly", n_per_class=2, subjects=2, seed=0)
    for tr in ds:
        assert np.array_equal(tr.joints[:, HAND_R], tr.hand)
        j = tr.joints
        for a, b in [(4, 6), (6, 8), (8, 10), (10, 12), (0, 4), (0, 3), (3, 5), (5, 7)]:
            seg = np.linalg.norm(j[:, a] - j[:, b], axis=1)
            assert np.ptp(seg) < 1e-9, (a, b)
        body = BodyModel.from_height(tr.meta["height_m"])
        assert np.isclose(np.linalg.norm(j[0, 4] - j[0, 6]), body.upper_arm_m)


def test_ends_within_target_areas_and_starts_within_start_area():
    """Ends lie in the target areas; starts in the start disc around the subject's own rest
    start (the layout's start carried with where the subject sits or stands)."""
    lay = hm.get_layout("sort_bins")
    ds = synthesize(lay, n_per_class=10, subjects=3, seed=2)
    profiles = {p["subject_id"]: SubjectProfile.from_dict(p) for p in ds.meta["subject_profiles"]}
    for tr in ds:
        end_err = np.linalg.norm(tr.hand[-1, :2] - lay.targets[tr.target, :2])
        assert end_err <= lay.target_radius_m[tr.target] + 1e-9
        _, rest = subject_place(lay, tr.start, profiles[tr.subject])
        start_err = np.linalg.norm(tr.hand[0, :2] - rest[:2])
        # the first frame is the motion onset (2.5–10 % of peak speed): < 1 cm from the rest start
        assert start_err <= lay.start_radius_m + 0.01


def test_deterministic_for_a_seed_and_different_across_seeds():
    a = synthesize("grid_2x2", n_per_class=3, seed=7, sensor="mediapipe30")
    b = synthesize("grid_2x2", n_per_class=3, seed=7, sensor="mediapipe30")
    c = synthesize("grid_2x2", n_per_class=3, seed=8, sensor="mediapipe30")
    assert a.equals(b)
    assert not np.allclose(a[0].hand[-1], c[0].hand[-1])


def test_early_segments_of_different_targets_overlap():
    """Reaches from the same start to different targets are hard to tell apart early."""
    lay = hm.get_layout("sort_bins")
    ds = synthesize(lay, n_per_class=10, subjects=4, seed=4)
    for start in range(lay.n_starts):
        at10, at90 = {}, {}
        for k in range(lay.n_targets):
            trs = [tr for tr in ds if tr.start == start and tr.target == k]
            at10[k] = np.array([tr.hand[int(0.1 * (len(tr) - 1))] for tr in trs])
            at90[k] = np.array([tr.hand[int(0.9 * (len(tr) - 1))] for tr in trs])
        for k in range(lay.n_targets - 1):
            gap10 = np.linalg.norm(at10[k].mean(0) - at10[k + 1].mean(0))
            spread10 = np.mean(np.linalg.norm(at10[k] - at10[k].mean(0), axis=1))
            gap90 = np.linalg.norm(at90[k].mean(0) - at90[k + 1].mean(0))
            assert gap10 < 2.0 * spread10  # class means closer than the within-class spread
            assert gap90 > 0.15  # ... while the ends are far apart


def test_lift_arc_where_an_object_is_carried():
    lay = hm.get_layout("handover")
    tr = sample_reach(lay, np.random.default_rng(0), target=0, start=0)
    line_z = np.linspace(tr.hand[0, 2], tr.hand[-1, 2], len(tr))
    assert np.max(tr.hand[:, 2] - line_z) > 0.5 * lay.lift_height_m


@pytest.mark.parametrize("name", ["grid_3x3", "assembly"])
def test_task_sequences(name):
    lay = hm.get_layout(name)
    ds = synthesize(name, n_per_class=4, subjects=2, seed=0, p_follow=1.0)
    seqs = {}
    for tr in ds:
        seqs.setdefault(tr.meta["sequence"], []).append(tr)
    for reaches in seqs.values():
        reaches.sort(key=lambda r: r.meta["step"])
        assert [r.target for r in reaches] == list(lay.procedure)
        if lay.kind == "assembly":  # continuous motion: each reach starts where the last ended
            for a, b in itertools.pairwise(reaches):
                assert np.allclose(a.hand[-1], b.hand[0])


def test_retarget_meets_boundary_conditions():
    p0, v0, a0, p1 = np.zeros(3), np.array([0.5, 0, 0]), np.array([0, 1.0, 0]), np.ones(3) * 0.3
    t = np.linspace(0, 0.6, 601)
    pos, vel = minimum_jerk_retarget(p0, v0, a0, p1, 0.6, t)
    assert np.allclose(pos[0], p0) and np.allclose(vel[0], v0)
    assert np.allclose(pos[-1], p1) and np.allclose(vel[-1], 0, atol=1e-12)
    acc0 = (vel[1] - vel[0]) / (t[1] - t[0])
    assert np.allclose(acc0, a0, atol=0.05)
    assert np.allclose(np.gradient(pos[:, 0], t), vel[:, 0], atol=1e-3)


def test_bad_arguments():
    with pytest.raises(ValueError, match="sort_bins"):
        synthesize("nope")
    with pytest.raises(ValueError, match="vicon120"):
        synthesize("grid_2x2", sensor="nope")
    with pytest.raises(ValueError, match="n_per_class"):
        synthesize("grid_2x2", n_per_class=0)
    with pytest.raises(ValueError, match="target"):
        sample_reach("grid_2x2", np.random.default_rng(0), target=9)
