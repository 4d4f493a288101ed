"""Tests of `human_models.body`: anthropometry, arm IK, trunk lean, resting arm, arm angles."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from human_models.body import BodyModel, skeleton_from_hand
from human_models.data import JOINT_NAMES

J = {name: i for i, name in enumerate(JOINT_NAMES)}
BASE = np.array([-0.05, 0.0, 0.0])


def _min_jerk_path(p0: np.ndarray, p1: np.ndarray, n: int = 150, lift: float = 0.08) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)
    s = 10 * s**3 - 15 * s**4 + 6 * s**5
    path = p0 + s[:, None] * (p1 - p0)
    path[:, 2] += lift * np.sin(np.pi * s)
    return path


def _person_to_world(p: np.ndarray, base: np.ndarray, yaw: float) -> np.ndarray:
    c, s = np.cos(yaw), np.sin(yaw)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return p @ rz.T + base


def _segments(side: str) -> list[tuple[str, str]]:
    o = "l" if side == "r" else "r"
    return [
        ("neck", "clavicle_l"),
        ("neck", "clavicle_r"),
        ("neck", "shoulder_l"),
        ("neck", "shoulder_r"),
        ("clavicle_l", "shoulder_l"),
        ("clavicle_r", "shoulder_r"),
        ("shoulder_l", "shoulder_r"),
        (f"shoulder_{side}", f"elbow_{side}"),
        (f"elbow_{side}", f"wrist_{side}"),
        (f"wrist_{side}", f"hand_{side}"),
        (f"hand_{side}", f"fingertip_{side}"),
        (f"shoulder_{o}", f"elbow_{o}"),
        (f"elbow_{o}", f"wrist_{o}"),
        (f"wrist_{o}", f"hand_{o}"),
        (f"hand_{o}", f"fingertip_{o}"),
    ]


def _expected_length(body: BodyModel, a: str, b: str) -> float | None:
    kinds = {a.rsplit("_", 1)[0], b.rsplit("_", 1)[0]} if "_" in b else set()
    table = {
        frozenset({"shoulder", "elbow"}): body.upper_arm_m,
        frozenset({"elbow", "wrist"}): body.forearm_m,
        frozenset({"wrist", "hand"}): body.hand_m,
        frozenset({"hand", "fingertip"}): body.fingertip_m,
        frozenset({"clavicle", "shoulder"}): body.clavicle_m,
    }
    if a == "shoulder_l" and b == "shoulder_r":
        return 2 * body.half_shoulder_width_m
    return table.get(frozenset(kinds))


# --- BodyModel ----------------------------------------------------------------------------------


def test_from_height_scales_linearly_and_matches_table() -> None:
    b1, b2 = BodyModel.from_height(1.6), BodyModel.from_height(2.0)
    for name in (
        "upper_arm_m",
        "forearm_m",
        "hand_m",
        "fingertip_m",
        "half_shoulder_width_m",
        "clavicle_m",
        "neck_above_shoulder_m",
        "shoulder_height_standing_m",
        "shoulder_height_seated_m",
        "hip_height_standing_m",
        "hip_height_seated_m",
    ):
        v1, v2 = getattr(b1, name), getattr(b2, name)
        assert v1 > 0
        assert v2 / v1 == pytest.approx(2.0 / 1.6, rel=1e-12), name
    b = BodyModel.from_height(1.75)
    # Drillis & Contini ratios (Winter, Fig. 4.1)
    assert b.upper_arm_m == pytest.approx(0.186 * 1.75)
    assert b.forearm_m == pytest.approx(0.146 * 1.75)
    assert b.hand_m + b.fingertip_m == pytest.approx(0.108 * 1.75)
    assert 2 * b.half_shoulder_width_m == pytest.approx(0.259 * 1.75)
    assert b.shoulder_height_m("standing") == pytest.approx(0.818 * 1.75)
    assert b.hip_height_standing_m == pytest.approx(0.530 * 1.75)
    assert b.arm_length_m == pytest.approx(b.upper_arm_m + b.forearm_m + b.hand_m)
    assert b.shoulder_height_m("seated") < b.shoulder_height_m("standing")
    assert b.hip_height_seated_m < b.shoulder_height_seated_m
    assert BodyModel() == BodyModel.from_height(1.75, "right")


@pytest.mark.parametrize("height", [3.0, 1.0, float("nan"), -1.75])
def test_from_height_rejects_implausible_heights(height: float) -> None:
    with pytest.raises(ValueError, match="height_m"):
        BodyModel.from_height(height)


def test_bad_options_raise_value_error() -> None:
    with pytest.raises(ValueError, match="hand_side"):
        BodyModel.from_height(1.7, hand_side="both")  # type: ignore[arg-type]
    body = BodyModel()
    with pytest.raises(ValueError, match="posture"):
        body.shoulder_height_m("kneeling")  # type: ignore[arg-type]
    hand = np.array([[0.3, -0.2, 0.95]])
    with pytest.raises(ValueError, match="posture"):
        skeleton_from_hand(hand, body, BASE, posture="lying")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="finite"):
        skeleton_from_hand(np.array([[np.nan, 0.0, 1.0]]), body, BASE, posture="standing")
    with pytest.raises(ValueError, match="shape"):
        skeleton_from_hand(np.zeros((4, 2)), body, BASE, posture="standing")
    with pytest.raises(ValueError, match="max_reach_ratio"):
        skeleton_from_hand(hand, body, BASE, posture="standing", max_reach_ratio=1.2)


# --- skeleton_from_hand -------------------------------------------------------------------------


@pytest.mark.parametrize("side", ["right", "left"])
@pytest.mark.parametrize("posture", ["standing", "seated"])
def test_hand_joint_is_the_input_exactly(side: str, posture: str) -> None:
    sign = -1.0 if side == "right" else 1.0
    body = BodyModel.from_height(1.7, hand_side=side)  # type: ignore[arg-type]
    table = 0.9 if posture == "standing" else 0.72
    p = _min_jerk_path(np.array([0.2, 0.18 * sign, table + 0.03]), np.array([0.7, 0.1, table]))
    hand = _person_to_world(p, np.array([0.3, -0.4, 0.0]), 0.7)
    m = skeleton_from_hand(hand, body, np.array([0.3, -0.4, 0.0]), posture=posture, yaw_rad=0.7)  # type: ignore[arg-type]
    idx = J["hand_r"] if side == "right" else J["hand_l"]
    assert m.joints.shape == (150, 13, 3)
    assert m.arm_angles.shape == (150, 6)
    assert np.array_equal(m.joints[:, idx], hand)
    for arr in (m.joints, m.arm_angles, m.trunk_lean_rad, m.reach_ratio, m.shoulder_elevation_rad):
        assert np.all(np.isfinite(arr))


@settings(max_examples=40, deadline=None)
@given(
    height=st.floats(1.45, 2.05),
    side=st.sampled_from(["right", "left"]),
    posture=st.sampled_from(["standing", "seated"]),
    yaw=st.floats(-np.pi, np.pi),
    habit=st.floats(-0.4, 0.4),
    start=st.tuples(st.floats(0.1, 0.35), st.floats(-0.35, 0.35), st.floats(-0.55, -0.2)),
    target=st.tuples(st.floats(0.15, 1.0), st.floats(-0.7, 0.7), st.floats(-0.65, 0.0)),
    lift=st.floats(0.0, 0.2),
)
def test_segment_lengths_are_constant_and_angles_valid(
    height: float,
    side: str,
    posture: str,
    yaw: float,
    habit: float,
    start: tuple[float, float, float],
    target: tuple[float, float, float],
    lift: float,
) -> None:
    body = BodyModel.from_height(height, hand_side=side)  # type: ignore[arg-type]
    sh = body.shoulder_height_m(posture)  # type: ignore[arg-type]
    # start/target given relative to the shoulder midpoint (x forward, y left, z up)
    p0 = np.array(start) + np.array([0.0, 0.0, sh])
    p1 = np.array(target) + np.array([0.0, 0.0, sh])
    base = np.array([0.4, 0.2, 0.0])
    hand = _person_to_world(_min_jerk_path(p0, p1, 90, lift), base, yaw)
    m = skeleton_from_hand(
        hand,
        body,
        base,
        posture=posture,
        yaw_rad=yaw,
        elbow_habit_rad=habit,  # type: ignore[arg-type]
    )
    code = "r" if side == "right" else "l"
    assert np.array_equal(m.joints[:, J[f"hand_{code}"]], hand)
    for a, b in _segments(code):
        length = np.linalg.norm(m.joints[:, J[a]] - m.joints[:, J[b]], axis=1)
        assert np.ptp(length) < 1e-9, (a, b)
        want = _expected_length(body, a, b)
        if want is not None:
            np.testing.assert_allclose(length, want, atol=1e-9, err_msg=f"{a}-{b}")
    assert np.all(np.isfinite(m.arm_angles))
    elbow = m.arm_angles[:, 3]
    assert np.all((elbow >= 0.0) & (elbow <= np.pi))
    # the elbow flexion agrees with the law of cosines on the shoulder-wrist distance
    sw = np.linalg.norm(
        m.joints[:, J[f"wrist_{code}"]] - m.joints[:, J[f"shoulder_{code}"]], axis=1
    )
    u, f = body.upper_arm_m, body.forearm_m
    interior = np.arccos(np.clip((u**2 + f**2 - sw**2) / (2 * u * f), -1, 1))
    np.testing.assert_allclose(elbow, np.pi - interior, atol=1e-6)
    assert np.all(m.reach_ratio <= 0.92 + 1e-12)
    np.testing.assert_allclose(
        m.reach_ratio,
        np.linalg.norm(m.joints[:, J[f"hand_{code}"]] - m.joints[:, J[f"shoulder_{code}"]], axis=1)
        / body.arm_length_m,
        atol=1e-12,
    )
    # smooth path -> continuous angles and trunk: no branch flip or wrap-around between frames
    # (those move an angle by pi/2 or more). A smooth sweep may be fast: a hand passing near the
    # shoulder's polar axis at full reach turns the shoulder angles 0.25 rad per frame (of 90).
    assert np.max(np.abs(np.diff(m.arm_angles, axis=0))) < 0.5
    assert np.max(np.abs(np.diff(m.trunk_lean_rad))) < 0.1
    assert np.all(m.trunk_lean_rad >= 0.0)


def test_resting_arm_and_trunk_move_rigidly() -> None:
    body = BodyModel.from_height(1.8)
    p = _min_jerk_path(np.array([0.2, -0.2, 0.95]), np.array([0.85, 0.25, 0.92]))
    m = skeleton_from_hand(p, body, BASE, posture="standing")
    assert m.trunk_lean_rad.max() > 0.2  # the trunk does move
    rigid = [J[n] for n in ("neck", "clavicle_l", "clavicle_r", "shoulder_l", "shoulder_r")]
    rigid += [J[n] for n in ("elbow_l", "wrist_l", "hand_l", "fingertip_l")]
    pts = m.joints[:, rigid]
    d = np.linalg.norm(pts[:, :, None] - pts[:, None, :], axis=-1)
    assert np.max(np.ptp(d, axis=0)) < 1e-9
    # at rest the idle hand hangs below its shoulder, a little forward
    upright = m.joints[0]
    assert upright[J["hand_l"], 2] < upright[J["elbow_l"], 2] < upright[J["shoulder_l"], 2]
    assert upright[J["hand_l"], 0] > upright[J["shoulder_l"], 0]


@pytest.mark.parametrize("posture", ["standing", "seated"])
def test_lean_zero_near_positive_far(posture: str) -> None:
    body = BodyModel.from_height(1.75)
    sh = body.shoulder_height_m(posture)  # type: ignore[arg-type]
    near = np.array([[0.25, -0.2, sh - 0.35]])
    far = np.array([[0.75, -0.1, sh - 0.45]])
    mn = skeleton_from_hand(near, body, np.zeros(3), posture=posture)  # type: ignore[arg-type]
    mf = skeleton_from_hand(far, body, np.zeros(3), posture=posture)  # type: ignore[arg-type]
    assert mn.trunk_lean_rad[0] == 0.0
    assert mn.reach_ratio[0] < 0.82
    # the shoulder stays put for a near target (upright, no twist)
    assert mn.joints[0, J["shoulder_r"]] == pytest.approx([0.0, -body.half_shoulder_width_m, sh])
    assert mf.trunk_lean_rad[0] > 0.1
    assert mf.reach_ratio[0] <= 0.92
    # leaning brings the neck forward and down
    assert mf.joints[0, J["neck"], 0] > 0.05
    assert mf.joints[0, J["neck"], 2] < sh + body.neck_above_shoulder_m


def test_lean_is_smooth_and_respects_max_ratio() -> None:
    body = BodyModel.from_height(1.65)
    p = _min_jerk_path(np.array([0.2, -0.2, 0.93]), np.array([0.9, -0.1, 0.92]), n=400)
    for ratio in (0.8, 0.92, 1.0):
        m = skeleton_from_hand(p, body, BASE, posture="standing", max_reach_ratio=ratio)
        assert np.all(m.reach_ratio <= ratio + 1e-12)
        assert np.max(np.abs(np.diff(m.trunk_lean_rad))) < 0.02
        assert np.max(np.abs(np.diff(m.joints, axis=0))) < 0.02  # no joint jumps (metres/frame)
    lean = skeleton_from_hand(p, body, BASE, posture="standing").trunk_lean_rad
    assert lean[0] == 0.0 and lean[-1] > 0.2
    assert np.all(np.diff(lean) >= -1e-12)  # monotone reach outward -> monotone lean


@pytest.mark.parametrize(
    "point",
    [[3.0, 0.0, 1.0], [0.0, -0.5, 3.0], [-2.0, 0.5, 0.5], [0.0, -0.23, 0.0], [0.0, -0.23, 1.43]],
)
def test_no_nan_beyond_reach_or_degenerate(point: list[float]) -> None:
    body = BodyModel.from_height(1.75)
    hand = np.array([point, [0.4, -0.2, 0.9]])
    m = skeleton_from_hand(hand, body, np.zeros(3), posture="standing")
    for arr in (m.joints, m.arm_angles, m.trunk_lean_rad, m.reach_ratio, m.shoulder_elevation_rad):
        assert np.all(np.isfinite(arr))
    assert np.array_equal(m.joints[:, J["hand_r"]], hand)
    assert np.all(m.reach_ratio <= 0.92 + 1e-12)
    for a, b in _segments("r"):
        length = np.linalg.norm(m.joints[:, J[a]] - m.joints[:, J[b]], axis=1)
        assert np.ptp(length) < 1e-9, (a, b)


@pytest.mark.parametrize("posture", ["standing", "seated"])
def test_left_is_the_mirror_of_right(posture: str) -> None:
    right, left = BodyModel.from_height(1.7), BodyModel.from_height(1.7, hand_side="left")
    base = np.array([0.1, 0.3, 0.0])
    table = 0.9 if posture == "standing" else 0.72
    p = _min_jerk_path(np.array([0.3, 0.1, table + 0.03]), np.array([0.8, 0.45, table + 0.02]))
    mr = skeleton_from_hand(p, right, base, posture=posture, elbow_habit_rad=0.2)  # type: ignore[arg-type]
    mirror = np.array([1.0, -1.0, 1.0])
    p_m = (p - base) * mirror + base
    ml = skeleton_from_hand(p_m, left, base, posture=posture, elbow_habit_rad=0.2)  # type: ignore[arg-type]
    swap = [J[n[:-1] + {"l": "r", "r": "l"}[n[-1]]] if n[-2] == "_" else J[n] for n in JOINT_NAMES]
    expect = ((mr.joints - base) * mirror + base)[:, swap]
    np.testing.assert_allclose(ml.joints, expect, atol=1e-12)
    np.testing.assert_allclose(ml.arm_angles, mr.arm_angles, atol=1e-9)
    np.testing.assert_allclose(ml.trunk_lean_rad, mr.trunk_lean_rad, atol=1e-12)
    np.testing.assert_allclose(ml.reach_ratio, mr.reach_ratio, atol=1e-12)


def test_yaw_rotates_the_whole_body() -> None:
    body = BodyModel.from_height(1.8)
    p = _min_jerk_path(np.array([0.2, -0.2, 0.95]), np.array([0.8, 0.1, 0.92]))
    base = np.array([0.5, -0.3, 0.0])
    m0 = skeleton_from_hand(p + base, body, base, posture="standing")
    m1 = skeleton_from_hand(
        _person_to_world(p, base, 2.0), body, base, posture="standing", yaw_rad=2.0
    )
    np.testing.assert_allclose(m1.joints, _person_to_world(m0.joints - base, base, 2.0), atol=1e-12)
    np.testing.assert_allclose(m1.arm_angles, m0.arm_angles, atol=1e-9)


def test_natural_elbow_below_and_outward() -> None:
    body = BodyModel.from_height(1.75)
    p = _min_jerk_path(np.array([0.25, -0.25, 0.95]), np.array([0.55, -0.3, 1.0]))
    m = skeleton_from_hand(p, body, np.zeros(3), posture="standing")
    s, e, w = (m.joints[:, J[n]] for n in ("shoulder_r", "elbow_r", "wrist_r"))
    n = (w - s) / np.linalg.norm(w - s, axis=1, keepdims=True)
    off = (e - s) - np.sum((e - s) * n, axis=1, keepdims=True) * n  # elbow off the S-W line
    assert np.all(off[:, 2] < 0)  # below
    assert np.all(off[:, 1] < 0)  # outward (right side is -y)
    # a larger habit swings the elbow further out
    m2 = skeleton_from_hand(p, body, np.zeros(3), posture="standing", elbow_habit_rad=0.3)
    assert np.all(m2.joints[:, J["elbow_r"], 1] < m.joints[:, J["elbow_r"], 1])
    # the swivel moves the elbow, not the wrist (beyond the wrist-flexion cap's small coupling)
    np.testing.assert_allclose(m2.joints[:, J["wrist_r"]], m.joints[:, J["wrist_r"]], atol=2e-3)


# --- independent forward kinematics from the angles -----------------------------------------------


def _rx(a: np.ndarray) -> np.ndarray:
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([o, z, z, z, c, -s, z, s, c], axis=-1).reshape(-1, 3, 3)


def _ry(a: np.ndarray) -> np.ndarray:
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([c, z, s, z, o, z, -s, z, c], axis=-1).reshape(-1, 3, 3)


def _rz(a: np.ndarray) -> np.ndarray:
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack([c, -s, z, s, c, z, z, z, o], axis=-1).reshape(-1, 3, 3)


@pytest.mark.parametrize("posture", ["standing", "seated"])
def test_arm_angles_reproduce_elbow_and_wrist(posture: str) -> None:
    """Documented convention: trunk frame (x chest-forward, y left, z up the spine); reference
    upper-arm frame hanging down with columns (-z, -y, -x); intrinsic Y(pitch)-Z(roll)-X(yaw);
    the forearm is the upper arm's x axis rotated by +elbow about its y axis."""
    body = BodyModel.from_height(1.7)
    table = 0.9 if posture == "standing" else 0.72
    base = np.array([0.0, 0.1, 0.0])
    p = _min_jerk_path(np.array([0.2, -0.1, table + 0.04]), np.array([0.85, 0.35, table + 0.02]))
    m = skeleton_from_hand(p, body, base, posture=posture, yaw_rad=0.3)  # type: ignore[arg-type]
    jt = m.joints
    y_t = jt[:, J["shoulder_l"]] - jt[:, J["shoulder_r"]]
    y_t /= np.linalg.norm(y_t, axis=1, keepdims=True)
    z_t = jt[:, J["neck"]] - 0.5 * (jt[:, J["shoulder_l"]] + jt[:, J["shoulder_r"]])
    z_t /= np.linalg.norm(z_t, axis=1, keepdims=True)
    x_t = np.cross(y_t, z_t)
    r_t = np.stack([x_t, y_t, z_t], axis=-1)
    r0 = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])
    roll, pitch, yaw, elbow = (m.arm_angles[:, i] for i in range(4))
    r_u = r_t @ r0 @ _ry(pitch) @ _rz(roll) @ _rx(yaw)
    s = jt[:, J["shoulder_r"]]
    e_fk = s + body.upper_arm_m * r_u[:, :, 0]
    np.testing.assert_allclose(e_fk, jt[:, J["elbow_r"]], atol=1e-9)
    w_fk = e_fk + body.forearm_m * (r_u @ _ry(elbow))[:, :, 0]
    np.testing.assert_allclose(w_fk, jt[:, J["wrist_r"]], atol=1e-9)
    # shoulder elevation: angle between the upper arm and gravity
    cos_el = -r_u[:, 2, 0]
    np.testing.assert_allclose(np.cos(m.shoulder_elevation_rad), cos_el, atol=1e-9)
    # a forward reach flexes the shoulder (positive pitch) more at the far end
    assert pitch[-1] > pitch[0] and pitch[-1] > 0.5
