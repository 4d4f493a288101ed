"""The reaching arm: inverse kinematics of shoulder (3 DOF), elbow (1 DOF) and wrist along a hand
path, and its six angles.

Person frame (x forward, y left, z up), solved for a right arm (`human_models.body` mirrors
left-handed reaches). The posture constants are our modelling choices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from human_models.body.model import BodyModel
from human_models.body.vectors import EPS, cross, dot, euler_unwrapped, smooth_cap, turn, unit

_DOWN = np.array([0.0, 0.0, -1.0])

# --- natural posture -----------------------------------------------------------------------------
#: Natural hand segment (wrist -> palm centre): pointing from the shoulder toward the hand in the
#: horizontal plane, pitched this much below horizontal, toward the table (rad). Kept nearly flat so
#: that the fingertips of a hand just above a table stay about at the table top.
HAND_PITCH_DOWN_RAD = 0.15
#: Fingers curl toward the palm: finger direction = hand direction - this x back-of-hand normal.
FINGER_CURL = 0.1
#: The hand turns away from its natural direction only as far as keeps the wrist within this
#: fraction of upper arm + forearm from the shoulder (smooth saturation): the elbow never locks.
WRIST_REACH_FRACTION = 0.995
#: Largest wrist flexion/extension from the forearm (rad; a smooth cap from 60 % of it): beyond it
#: the hand turns with the forearm instead of keeping its natural direction (e.g. hand at the face).
WRIST_FLEX_MAX_RAD = 1.0
#: Swivel of the elbow about the shoulder-wrist line, outward from "below" (rad), before the
#: per-subject ``elbow_habit_rad``.
ELBOW_SWIVEL_OUT_RAD = 0.35
#: "Below" for the elbow swivel: gravity tilted backward (against the trunk's horizontal heading) by
#: this much, so that a hanging arm bends its elbow backward. The reference's singular directions
#: (arm pointing down-back, or up-front at this angle from vertical) are never reached in reaching.
SWIVEL_REF_BACK_RAD = 0.46
#: Upper-arm frame at the reference posture (columns in the trunk frame): x along the upper arm
#: (down), y the elbow's flexion axis (pointing right, so that flexions are positive), z = x × y
#: (backward). Shoulder angles are intrinsic Y-Z-X Euler angles from it.
_ARM_REST_FRAME = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])


def hand_direction(
    d_nat: np.ndarray, e_sp: np.ndarray, dist: np.ndarray, upper: float, fore: float, h: float
) -> np.ndarray:
    """The hand segment's direction d: `d_nat`, turned toward the shoulder -> hand line `e_sp` as
    far as the wrist W = P - h·d needs to stay reachable: |W - S| <= c·(U + F) iff
    cos∠(d, e_sp) >= κ (c = `WRIST_REACH_FRACTION`, smooth cap), and |W - S| >= 1.02·|U - F|
    (hard floor, reached only with the hand at the shoulder) so the triangle never degenerates."""
    dd = np.maximum(dist, EPS)
    kappa = (dist**2 + h**2 - (WRIST_REACH_FRACTION * (upper + fore)) ** 2) / (2.0 * dd * h)
    alpha_max = np.arccos(np.clip(kappa, -1.0, 1.0))
    kappa_in = (dist**2 + h**2 - (1.02 * abs(upper - fore)) ** 2) / (2.0 * dd * h)
    alpha_min = np.arccos(np.clip(kappa_in, -1.0, 1.0))
    alpha_nat = np.arccos(np.clip(dot(d_nat, e_sp), -1.0, 1.0))
    alpha = np.maximum(smooth_cap(alpha_nat, 0.75 * alpha_max, alpha_max), alpha_min)
    return turn(e_sp, d_nat, alpha)


def two_link(
    s: np.ndarray,
    wrist: np.ndarray,
    upper: float,
    fore: float,
    ref: np.ndarray,
    swivel: float,
    fallback: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Elbow of the shoulder-elbow-wrist triangle: on the circle about the shoulder-wrist line,
    at `swivel` outward from `ref` ("below"). Returns elbow, the unit shoulder-wrist line, the
    unit forearm direction and the unit swivel direction, each (T, 3)."""
    sw = wrist - s
    d_sw = np.linalg.norm(sw, axis=1)
    n_sw = unit(sw, fallback)
    cos_sh = (upper**2 + d_sw**2 - fore**2) / (2.0 * upper * np.maximum(d_sw, EPS))
    cos_sh = np.clip(cos_sh, -1.0, 1.0)
    sin_sh = np.sqrt(1.0 - cos_sh**2)
    # swivel basis: e1 "below" (fallback only where the arm points along `ref`, down-back, or
    # opposite it, never while reaching), e2 outward (-y for the right arm reaching forward)
    e1 = unit(ref - dot(ref, n_sw)[:, None] * n_sw, unit(cross(n_sw, [0.0, 1.0, 0.0]), _DOWN))
    e2 = cross(e1, n_sw)
    s_dir = np.cos(swivel) * e1 + np.sin(swivel) * e2
    elbow = s + upper * (cos_sh[:, None] * n_sw + sin_sh[:, None] * s_dir)
    # (the triangle is never degenerate, see `hand_direction`: |wrist - elbow| = forearm)
    x_f = unit(wrist - elbow, n_sw)
    return elbow, n_sw, x_f, s_dir


@dataclass(frozen=True)
class ArmPose:
    """The reaching arm per frame (T, 3) each: elbow position, unit upper-arm and forearm
    directions, unit elbow flexion axis `k_e`, unit hand direction and back-of-hand normal,
    fingertip position."""

    elbow: np.ndarray
    x_u: np.ndarray
    x_f: np.ndarray
    k_e: np.ndarray
    d_hand: np.ndarray
    z_h: np.ndarray
    tip: np.ndarray


def reaching_arm(
    p: np.ndarray, s: np.ndarray, rot: np.ndarray, body: BodyModel, swivel: float
) -> ArmPose:
    """The arm from shoulder `s` (T, 3) to hand `p` (T, 3), trunk rotations `rot` (T, 3, 3),
    elbow swivelled `swivel` rad outward.

    The hand segment continues the shoulder -> hand direction pitched toward the table (a blend
    with "down" fading out as the arm stretches); the elbow lies on the circle of the two-link
    solution, swivelled outward from "below" the shoulder-wrist line.
    """
    upper, fore, hand_len = body.upper_arm_m, body.forearm_m, body.hand_m
    sp = p - s
    dist = np.linalg.norm(sp, axis=1)
    e_sp = unit(sp, _DOWN)
    # natural hand direction: horizontal from the shoulder toward the hand, pitched down a little
    fwd = unit(rot[:, :, 0] * [1.0, 1.0, 0.0], np.array([1.0, 0.0, 0.0]))
    horiz = unit(sp * [1.0, 1.0, 0.0] + 0.15 * fwd, fwd)
    d_nat = np.cos(HAND_PITCH_DOWN_RAD) * horiz + np.sin(HAND_PITCH_DOWN_RAD) * _DOWN
    ref = np.sin(SWIVEL_REF_BACK_RAD) * -fwd + np.cos(SWIVEL_REF_BACK_RAD) * _DOWN
    # pass 1: the natural hand direction gives a forearm; pass 2: the hand turns toward that
    # forearm where the wrist would flex more than WRIST_FLEX_MAX_RAD (a smooth cap)
    d_hand = hand_direction(d_nat, e_sp, dist, upper, fore, hand_len)
    _, _, x_f1, _ = two_link(s, p - hand_len * d_hand, upper, fore, ref, swivel, e_sp)
    flex1 = np.arccos(np.clip(dot(d_nat, x_f1), -1.0, 1.0))
    keep = smooth_cap(flex1, 0.6 * WRIST_FLEX_MAX_RAD, WRIST_FLEX_MAX_RAD)
    d_nat2 = turn(x_f1, d_nat, keep)  # at `keep` from the forearm, toward the natural direction
    d_hand = hand_direction(d_nat2, e_sp, dist, upper, fore, hand_len)
    wrist = p - hand_len * d_hand
    elbow, n_sw, x_f, s_dir = two_link(s, wrist, upper, fore, ref, swivel, e_sp)
    x_u = (elbow - s) / upper
    # hand segment, palm and fingertip
    k_e = cross(n_sw, s_dir)  # elbow flexion axis (left for a forward reach): unit
    z_f = cross(x_f, k_e)
    trunk_up = rot[:, :, 2]
    back = trunk_up + 0.5 * z_f  # back of the hand: up; the forearm's dorsal side breaks ties
    z_h = unit(back - dot(back, d_hand)[:, None] * d_hand, z_f)
    tip = p + body.fingertip_m * unit(d_hand - FINGER_CURL * z_h, d_hand)
    return ArmPose(elbow, x_u, x_f, k_e, d_hand, z_h, tip)


def arm_angles(rot: np.ndarray, arm: ArmPose) -> tuple[np.ndarray, np.ndarray]:
    """(T, 6) arm angles (rad, order `ARM_ANGLE_NAMES`) of `arm` in the trunk frame of `rot`,
    and (T,) shoulder elevation (rad from straight down)."""
    x_u, x_f, k_e, d_hand, z_h = arm.x_u, arm.x_f, arm.k_e, arm.d_hand, arm.z_h
    y_u = -k_e  # ⊥ x_u (the elbow plane contains n_sw and s_dir); right: flexions positive
    r_upper = np.stack([x_u, y_u, cross(x_u, y_u)], axis=-1)
    q_sh = _ARM_REST_FRAME.T @ np.swapaxes(rot, 1, 2) @ r_upper  # rot: trunk frame columns
    pitch_sh, roll_sh, yaw_sh = euler_unwrapped(q_sh, "YZX").T
    y_f = k_e  # forearm frame: z_f = x_f × k_e is the dorsal side (up for a palm-down reach)
    r_fore = np.stack([x_f, y_f, cross(x_f, y_f)], axis=-1)
    r_hand = np.stack([d_hand, cross(z_h, d_hand), z_h], axis=-1)
    q_hand = np.swapaxes(r_fore, 1, 2) @ r_hand
    roll_h, pitch_h, _dev = euler_unwrapped(q_hand, "XYZ").T
    elbow_flex = np.arccos(np.clip(dot(x_u, x_f), -1.0, 1.0))
    angles = np.stack([roll_sh, pitch_sh, yaw_sh, elbow_flex, roll_h, pitch_h], axis=1)
    elevation = np.arccos(np.clip(dot(x_u, _DOWN), -1.0, 1.0))
    return angles, elevation
