"""The trunk: its upright joints, its lean and twist toward a far hand, and the resting arm.

Person frame (x forward, y left, z up, origin at the floor below the shoulder midpoint), solved
for a right-handed reach (`human_models.body` mirrors left-handed ones). The lean and twist
constants are our modelling choices.
"""

from __future__ import annotations

import functools

import numpy as np

from human_models.body.model import JOINT_INDEX, BodyModel
from human_models.body.vectors import EPS, cross, dot, rodrigues, smooth_cap, unit
from human_models.data import N_JOINTS

#: The trunk starts to lean once the upright reach ratio exceeds ``max_reach_ratio - width``.
LEAN_ONSET_WIDTH = 0.10
#: Largest trunk lean (rad); beyond it the trunk translates toward the hand (a step / a slide).
MAX_LEAN_RAD = np.pi / 3
#: Softness (m) of the lean's approach to its limit (`lean`).
LEAN_SOFT_M = 0.02
#: The trunk leans toward the hand, biased forward by this much (m) so the direction is defined.
LEAN_FORWARD_BIAS_M = 0.25
#: Axial trunk rotation toward the hand for far reaches: a fraction of the rotation that would
#: point the reaching shoulder at the hand, at most `MAX_TWIST_RAD`, fading in with the lean.
TWIST_GAIN = 0.5
MAX_TWIST_RAD = 0.4
# Resting arm in the trunk frame: (upper-arm flexion, abduction, elbow flexion) in rad per posture.
_REST = {"standing": (0.10, 0.08, 0.30), "seated": (0.25, 0.10, 1.35)}


def trunk_offsets(body: BodyModel, shoulder_h: float) -> np.ndarray:
    """(13, 3) upright joint positions in the person frame for the trunk joints (others zero)."""
    off = np.zeros((N_JOINTS, 3))
    mid = np.array([0.0, 0.0, shoulder_h])
    off[JOINT_INDEX["neck"]] = mid + np.array([0.0, 0.0, body.neck_above_shoulder_m])
    medial = body.half_shoulder_width_m - body.clavicle_m
    for side, sign in (("l", 1.0), ("r", -1.0)):
        off[JOINT_INDEX[f"clavicle_{side}"]] = mid + np.array([0.0, sign * medial, 0.0])
        off[JOINT_INDEX[f"shoulder_{side}"]] = mid + np.array(
            [0.0, sign * body.half_shoulder_width_m, 0.0]
        )
    return off


@functools.lru_cache(maxsize=256)
def rest_arm(body: BodyModel, posture: str) -> np.ndarray:
    """(4, 3) resting left arm (elbow, wrist, hand, fingertip) relative to its shoulder, trunk
    frame: hanging down and a little forward/outward, elbow slightly bent (forearm on the lap or
    the table edge when seated)."""
    flex, abd, elbow = _REST[posture]
    # upper arm: down, rotated forward by `flex` and outward (to +y for the left arm) by `abd`
    upper = np.array([np.sin(flex) * np.cos(abd), np.sin(abd), -np.cos(flex) * np.cos(abd)])
    # forearm: the upper arm rotated forward by `elbow` about the flexion axis (left, mostly)
    axis = unit(cross(upper, [1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    axis = axis if axis[1] > 0 else -axis
    fore = rodrigues(axis[None], np.array([-elbow]))[0] @ upper
    # inward a little (toward the body midline, -y for the left arm)
    fore = unit(fore + np.array([0.0, -0.15, 0.0]), fore)
    hand_dir = unit(fore + np.array([0.0, 0.0, -0.25]), fore)
    elbow_p = body.upper_arm_m * upper
    wrist_p = elbow_p + body.forearm_m * fore
    hand_p = wrist_p + body.hand_m * hand_dir
    tip_p = hand_p + body.fingertip_m * unit(hand_dir + np.array([0.0, 0.0, -0.3]), hand_dir)
    out = np.stack([elbow_p, wrist_p, hand_p, tip_p])
    out.setflags(write=False)
    return out


def lean(
    p: np.ndarray, shoulder0: np.ndarray, hip: np.ndarray, arm_len: float, max_ratio: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Trunk motion per frame: rotations (T, 3, 3) about the hip, translations (T, 3), lean and
    twist angles (T,), all in the person frame for a right-handed reach.

    The desired reach ratio is a C¹ saturation of the upright one (`smooth_cap`: equal below
    ``max_ratio - LEAN_ONSET_WIDTH``, always below ``max_ratio``). The trunk first twists about
    the vertical toward the hand (`TWIST_GAIN`), then leans about a horizontal axis through the
    hip, toward the hand: the lean angle θ solves |hand - shoulder(θ)| = ratio · arm length exactly
    (the squared distance is a sinusoid A + B cos θ + C sin θ): the smallest positive root, or the
    closest approach when there is none, at most `MAX_LEAN_RAD`. Any remaining excess is taken by
    translating the trunk toward the hand (a step, or a slide on the chair).
    """
    t = p.shape[0]
    up = np.array([0.0, 0.0, 1.0])
    rho0 = np.linalg.norm(p - shoulder0, axis=1) / arm_len
    width = min(LEAN_ONSET_WIDTH, 0.5 * max_ratio)
    onset = max_ratio - width
    rho = smooth_cap(rho0, onset, max_ratio)
    need = rho0 > onset
    theta, psi = np.zeros(t), np.zeros(t)
    rot = np.broadcast_to(np.eye(3), (t, 3, 3)).copy()
    shift = np.zeros((t, 3))
    if not np.any(need):
        return rot, shift, theta, psi
    q = p - hip
    # twist: rotate the shoulder's azimuth (about the hip) toward the hand's, fading in (C¹)
    az_hand = np.arctan2(q[:, 1], q[:, 0] + LEAN_FORWARD_BIAS_M)
    az_sh = np.arctan2(shoulder0[1] - hip[1], shoulder0[0] - hip[0])
    psi_full = np.angle(np.exp(1j * (az_hand - az_sh)))
    fade = np.tanh((np.maximum(rho0 - onset, 0.0) / width) ** 2)
    psi = MAX_TWIST_RAD * np.tanh(TWIST_GAIN * psi_full / MAX_TWIST_RAD) * fade
    twist = rodrigues(np.broadcast_to(up, (t, 3)), psi)
    v = np.einsum("tij,j->ti", twist, shoulder0 - hip)
    # lean direction: horizontal, toward the hand, biased forward
    dirn = unit(q * [1.0, 1.0, 0.0] + [LEAN_FORWARD_BIAS_M, 0.0, 0.0], np.array([1.0, 0, 0]))
    k = cross(up, dirn)  # unit: dirn is horizontal
    kv, kq = dot(k, v), dot(k, q)
    a = dot(q, q) + dot(v, v) - 2.0 * kv * kq
    b = -2.0 * (dot(q, v) - kv * kq)
    c = -2.0 * dot(q, cross(k, v))
    amp = np.maximum(np.hypot(b, c), EPS)
    phi = np.arctan2(c, b)
    # The lean helps only when C < 0 (the hand is ahead along the lean direction); the closest
    # approach is then at φ + π in (0, π). The best the lean can do within `MAX_LEAN_RAD` is d_lo;
    # the lean aims at a distance softly kept above it (softplus, LEAN_SOFT_M) so that the root
    # stays clear of the tangency, where it would move infinitely fast; the rest is translation.
    theta_lo = np.clip(phi + np.pi, 0.0, MAX_LEAN_RAD)
    d_lo = np.sqrt(np.maximum(a + b * np.cos(theta_lo) + c * np.sin(theta_lo), 0.0))
    r = rho * arm_len
    r_lean = d_lo + LEAN_SOFT_M * np.logaddexp(0.0, (r - d_lo) / LEAN_SOFT_M)
    cos_arg = np.clip((r_lean**2 - a) / amp, -1.0, 1.0)
    # the smallest positive root φ + arccos(·)
    sol = np.clip(phi + np.arccos(cos_arg), 0.0, theta_lo)
    theta = np.where(need & (c < 0.0), sol, 0.0)
    rot = rodrigues(k, theta) @ twist
    shoulder = hip + np.einsum("tij,j->ti", rot, shoulder0 - hip)
    gap = p - shoulder
    dist = np.linalg.norm(gap, axis=1)
    excess = np.maximum(dist - rho * arm_len, 0.0)
    shift = excess[:, None] * gap / np.maximum(dist, EPS)[:, None]
    return rot, shift, theta, psi
