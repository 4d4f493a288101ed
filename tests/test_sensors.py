"""Tests of `human_models.sensors`: presets, resampling, the noise/dropout model."""

from __future__ import annotations

import math

import numpy as np
import pytest

from human_models import (
    JOINT_NAMES,
    N_JOINTS,
    SENSOR_NAMES,
    SENSORS,
    ReachTrajectory,
    SensorPreset,
    apply_sensor,
    get_sensor,
    resample,
)
from tests._reaches import rigid_body_reach

HAND_R = JOINT_NAMES.index("hand_r")


def min_jerk_reach(
    rate_hz: float = 120.0,
    duration_s: float = 1.2,
    start=(0.18, -0.2, 0.93),
    end=(0.45, 0.1, 0.92),
    target: int = 0,
) -> ReachTrajectory:
    """A min-jerk reach with a rigid 13-joint body following the hand (hand_r == hand)."""
    t = np.arange(round(duration_s * rate_hz) + 1) / rate_hz
    offsets = np.linspace([-0.4, 0.3, 0.5], [0.05, -0.05, 0.0], N_JOINTS)
    offsets[HAND_R] = 0.0
    angles = np.stack([np.sin(k * t + 0.3 * k) for k in range(1, 7)], axis=1)
    return rigid_body_reach(
        t,
        start,
        end,
        offsets=offsets,
        stretch=-0.3,
        arm_angles=angles,
        target=target,
        meta={"rate_hz": rate_hz, "source": "test"},
    )


def linear_traj(rate_hz: float, duration_s: float = 1.0) -> ReachTrajectory:
    t = np.arange(round(duration_s * rate_hz) + 1) / rate_hz + 0.25
    a, b = np.array([0.1, -0.2, 0.9]), np.array([0.3, 0.5, -0.1])
    hand = a + t[:, None] * b
    joints = hand[:, None, :] + np.arange(N_JOINTS)[None, :, None] * 0.01 * t[:, None, None]
    angles = 0.1 * np.arange(6)[None] - 0.7 * t[:, None]
    return ReachTrajectory(t=t, hand=hand, joints=joints, arm_angles=angles, target=1)


def test_preset_table():
    assert set(SENSOR_NAMES) == {"none", "vicon120", "kinect30", "depthcam30", "mediapipe30"}
    assert SENSOR_NAMES == tuple(SENSORS)
    assert get_sensor("vicon120").rate_hz == 120.0
    for name in ("kinect30", "depthcam30", "mediapipe30"):
        assert get_sensor(name).rate_hz == 30.0
    assert get_sensor("vicon120").noise_std_m < 0.001
    assert get_sensor("vicon120").dropout_rate == 0 == get_sensor("vicon120").spike_rate
    # noisier trackers are noisier
    assert (
        SENSORS["vicon120"].noise_std_m
        < SENSORS["depthcam30"].noise_std_m
        < SENSORS["kinect30"].noise_std_m
        < SENSORS["mediapipe30"].noise_std_m
    )
    assert SENSORS["mediapipe30"].dropout_rate > SENSORS["kinect30"].dropout_rate
    for name, preset in SENSORS.items():
        assert preset.name == name and preset.description
    custom = SensorPreset("x", 10.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0)
    assert get_sensor(custom) is custom


def test_get_sensor_unknown_lists_names():
    with pytest.raises(ValueError, match="mediapipe30") as ei:
        get_sensor("vicon")
    assert "vicon120" in str(ei.value)


@pytest.mark.parametrize(
    "kw",
    [
        {"rate_hz": -1.0},
        {"noise_std_m": float("nan")},
        {"dropout_rate": 1.0},
        {"spike_rate": -0.1},
        {"dropout_mean_frames": 0.5},
        {"drift_tau_s": 0.0},
    ],
)
def test_preset_validation(kw):
    args = {
        "name": "x",
        "rate_hz": 30.0,
        "noise_std_m": 0.0,
        "drift_std_m": 0.0,
        "dropout_rate": 0.0,
        "dropout_mean_frames": 1.0,
        "spike_rate": 0.0,
        "spike_std_m": 0.0,
    }
    args.update(kw)
    with pytest.raises(ValueError, match=next(iter(kw))):
        SensorPreset(**args)


# -- resample --------------------------------------------------------------------------------------


def test_resample_identity_at_same_rate():
    tr = min_jerk_reach(120.0)
    out = resample(tr, 120.0)
    assert out.equals(tr.replace(meta={**tr.meta, "rate_hz": 120.0}))
    assert np.array_equal(out.t, tr.t) and np.array_equal(out.hand, tr.hand)
    assert np.array_equal(out.joints, tr.joints)


@pytest.mark.parametrize("kind", ["cubic", "linear"])
@pytest.mark.parametrize(("src", "dst"), [(120.0, 30.0), (100.0, 37.0), (30.0, 120.0)])
def test_resample_linear_function_exact(kind, src, dst):
    tr = linear_traj(src)
    out = resample(tr, dst, kind=kind)
    t = out.t
    assert np.allclose(np.diff(t), 1.0 / dst, rtol=0, atol=1e-12)
    assert t[0] == tr.t[0] and t[-1] <= tr.t[-1] + 1e-12 and tr.t[-1] - t[-1] < 1.0 / dst
    a, b = np.array([0.1, -0.2, 0.9]), np.array([0.3, 0.5, -0.1])
    np.testing.assert_allclose(out.hand, a + t[:, None] * b, rtol=0, atol=1e-12)
    want_j = out.hand[:, None, :] + np.arange(N_JOINTS)[None, :, None] * 0.01 * t[:, None, None]
    np.testing.assert_allclose(out.joints, want_j, rtol=0, atol=1e-12)
    np.testing.assert_allclose(
        out.arm_angles, 0.1 * np.arange(6)[None] - 0.7 * t[:, None], rtol=0, atol=1e-12
    )
    assert out.meta["rate_hz"] == dst and out.rate_hz == dst


def test_resample_cubic_accuracy_on_smooth_reach():
    fine = min_jerk_reach(1200.0)
    coarse = resample(fine, 120.0, kind="linear")  # exact samples of the same curve at 120 Hz
    back = resample(coarse, 1200.0)
    np.testing.assert_allclose(back.hand, fine.hand[: len(back)], atol=2e-5)


def test_resample_nan_frames_stay_nan():
    tr = linear_traj(100.0)
    hand = np.array(tr.hand)
    hand[40] = np.nan
    tr = tr.replace(hand=hand)
    for kind in ("cubic", "linear"):
        out = resample(tr, 30.0, kind=kind)
        bad = (out.t > tr.t[39] + 1e-12) & (out.t < tr.t[41] - 1e-12)
        assert bad.any()
        assert np.all(np.isnan(out.hand[bad]))
        assert np.all(np.isfinite(out.hand[~bad]))
        assert np.all(np.isfinite(out.joints))  # joints had no NaN


def test_resample_rejects_bad_arguments():
    tr = linear_traj(100.0)
    with pytest.raises(ValueError, match="rate_hz"):
        resample(tr, 0.0)
    with pytest.raises(ValueError, match="linear"):
        resample(tr, 30.0, kind="spline")  # type: ignore[arg-type]


# -- apply_sensor ----------------------------------------------------------------------------------


def _truth_on(tr: ReachTrajectory, out: ReachTrajectory) -> ReachTrajectory:
    return resample(tr, out.rate_hz)


def test_vicon_noise_is_sub_mm():
    tr = min_jerk_reach(120.0, duration_s=3.0)
    out = apply_sensor(tr, "vicon120", np.random.default_rng(0))
    err = out.hand - tr.hand
    assert np.all(np.isfinite(err))
    assert 0.0003 < err.std() < 0.001  # noise is added, and it is below 1 mm
    assert np.abs(out.joints - tr.joints).std() < 0.001


def test_mediapipe_has_dropouts_and_spikes():
    rng = np.random.default_rng(1)
    tr = min_jerk_reach(120.0, duration_s=2.0)
    outs = [apply_sensor(tr, "mediapipe30", rng) for _ in range(20)]
    hand = np.concatenate([o.hand for o in outs])
    truth = np.concatenate([_truth_on(tr, o).hand for o in outs])
    dropped = np.isnan(hand).any(axis=1)
    assert 0.03 < dropped.mean() < 0.35
    err = np.linalg.norm(hand[~dropped] - truth[~dropped], axis=1)
    # 1.8 cm white + 1 cm drift gives |err| > 12 cm essentially never; spikes (8 cm/axis) do
    assert (err > 0.12).sum() >= 5
    assert np.median(err) > 0.015


def test_dropouts_are_whole_nan_rows():
    tr = min_jerk_reach(120.0, duration_s=4.0)
    out = apply_sensor(tr, "mediapipe30", np.random.default_rng(3))
    h = np.isnan(out.hand)
    rows = h.any(axis=1)
    assert rows.any()
    assert np.array_equal(h.all(axis=1), rows)
    j = np.isnan(out.joints).reshape(len(out), -1)
    assert np.array_equal(j.all(axis=1), rows) and np.array_equal(j.any(axis=1), rows)
    a = np.isnan(out.arm_angles)
    assert np.array_equal(a.all(axis=1), rows) and np.array_equal(a.any(axis=1), rows)


@pytest.mark.parametrize("name", ["vicon120", "kinect30", "depthcam30", "mediapipe30"])
def test_rate_after_apply_sensor(name):
    tr = min_jerk_reach(120.0)
    out = apply_sensor(tr, name, np.random.default_rng(0))
    rate = SENSORS[name].rate_hz
    assert out.meta["rate_hz"] == rate and out.rate_hz == rate
    assert out.meta["sensor"] == name and out.meta["clean"] is False
    assert out.meta["source"] == "test"
    np.testing.assert_allclose(np.diff(out.t), 1.0 / rate, rtol=0, atol=1e-12)
    assert out.t[0] == tr.t[0] and abs(out.t[-1] - tr.t[-1]) < 1.0 / rate
    assert out.target == tr.target and out.joints.shape == (len(out), N_JOINTS, 3)


def test_none_sensor_is_exact():
    tr = min_jerk_reach(120.0)
    out = apply_sensor(tr, "none", np.random.default_rng(0))
    assert np.array_equal(out.t, tr.t) and np.array_equal(out.hand, tr.hand)
    assert np.array_equal(out.joints, tr.joints)
    assert out.meta["clean"] is True and out.meta["sensor"] == "none"


def test_determinism_for_a_seed():
    tr = min_jerk_reach(120.0)
    a = apply_sensor(tr, "mediapipe30", np.random.default_rng(42))
    b = apply_sensor(tr, "mediapipe30", np.random.default_rng(42))
    c = apply_sensor(tr, "mediapipe30", np.random.default_rng(43))
    assert a.equals(b)
    assert not a.equals(c)


def test_apply_sensor_leaves_input_unchanged():
    tr = min_jerk_reach(120.0)
    before = tr.replace()
    meta_before = dict(tr.meta)
    for name in SENSOR_NAMES:
        apply_sensor(tr, name, np.random.default_rng(0))
    assert tr.equals(before) and tr.meta == meta_before
    assert "sensor" not in tr.meta


def test_hand_stays_on_the_hand_joint():
    tr = min_jerk_reach(120.0)
    out = apply_sensor(tr, "kinect30", np.random.default_rng(5))
    assert np.array_equal(out.hand, out.joints[:, HAND_R], equal_nan=True)
    # other joints get their own, independent error
    e = out.joints - _truth_on(tr, out).joints
    ok = np.isfinite(e[:, 0, 0])
    assert not np.allclose(e[ok, 0], e[ok, 1])


def test_spike_rate_and_size():
    preset = SensorPreset("spiky", 30.0, 0.0, 0.0, 0.0, 1.0, 0.1, 0.05)
    tr = min_jerk_reach(30.0, duration_s=60.0)
    out = apply_sensor(tr, preset, np.random.default_rng(0))
    err = out.hand - tr.hand
    spiked = np.any(err != 0.0, axis=1)
    n = len(out)
    assert abs(spiked.mean() - 0.1) < 4 * math.sqrt(0.1 * 0.9 / n)
    assert abs(err[spiked].std() - 0.05) < 0.01


def test_dropout_statistics():
    preset = SensorPreset("drops", 30.0, 0.0, 0.0, 0.03, 5.0, 0.0, 0.0)
    tr = min_jerk_reach(30.0, duration_s=400.0)
    out = apply_sensor(tr, preset, np.random.default_rng(0))
    drop = np.isnan(out.hand[:, 0])
    r, L = 0.03, 5.0
    assert abs(drop.mean() - r * L / (1 - r + r * L)) < 0.03
    edges = np.diff(np.concatenate([[0], drop.astype(int), [0]]))
    bursts = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    # adjacent bursts merge, so the observed mean is a little above L
    assert L * 0.8 < bursts.mean() < L * 1.4
    assert np.all(np.isfinite(out.hand[~drop]))
    np.testing.assert_array_equal(out.hand[~drop], tr.hand[~drop])


def test_drift_is_slow_with_the_stated_std():
    preset = SensorPreset("drift", 30.0, 0.0, 0.01, 0.0, 1.0, 0.0, 0.0, drift_tau_s=1.0)
    tr = min_jerk_reach(30.0, duration_s=100.0)
    out = apply_sensor(tr, preset, np.random.default_rng(0))
    err = out.joints - tr.joints  # 13 joints x 3 axes of independent drift
    assert 0.008 < err.std() < 0.012
    # frame-to-frame changes are much smaller than the drift itself (it is correlated)
    assert np.diff(err, axis=0).std() < 0.3 * err.std()


def test_latency_delays_the_signal():
    preset = SensorPreset("late", 30.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, latency_s=0.1)
    tr = linear_traj(120.0)
    out = apply_sensor(tr, preset, np.random.default_rng(0))
    a, b = np.array([0.1, -0.2, 0.9]), np.array([0.3, 0.5, -0.1])
    late = out.t >= tr.t[0] + 0.1
    np.testing.assert_allclose(out.hand[late], a + (out.t[late, None] - 0.1) * b, atol=1e-12)
    np.testing.assert_allclose(
        out.hand[~late], np.broadcast_to(tr.hand[0], (int((~late).sum()), 3))
    )
    assert out.meta["clean"] is False


def test_arm_angle_noise_is_proportional():
    tr = min_jerk_reach(120.0, duration_s=5.0)
    out = apply_sensor(tr, "mediapipe30", np.random.default_rng(0))
    e = out.arm_angles - _truth_on(tr, out).arm_angles
    want = math.sqrt(2.0) * SENSORS["mediapipe30"].noise_std_m / 0.30
    assert abs(np.nanstd(e) - want) < 0.2 * want


def test_apply_sensor_rejects_bad_rng():
    with pytest.raises(TypeError, match="Generator"):
        apply_sensor(min_jerk_reach(), "vicon120", 0)  # type: ignore[arg-type]
