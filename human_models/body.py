"""The human body: anthropometric segment lengths and the 13-joint upper body along a hand path.

`skeleton_from_hand` turns a hand path into a full upper-body motion: a trunk that leans forward
about the hips when the hand would be out of reach, inverse kinematics of the reaching arm (shoulder
3 DOF, elbow 1 DOF, wrist), and a resting non-reaching arm; then the joints by forward kinematics.

Frames and units: metres, radians, world frame z-up (as in `human_models.layouts`). The person's
shoulder midpoint is above ``base`` (a floor point) and the person faces +x rotated by ``yaw_rad``
about z; the right hand side is -y at yaw 0. The *person frame* is the world frame translated to
``base`` and rotated by ``-yaw_rad``: x forward, y to the person's left, z up. The *trunk frame* is
the person frame rotated with the trunk lean (x forward out of the chest, y to the left, z up the
spine); PFT measures the arm angles in a frame "attached to the back of the user"
(Pérez-D'Arpino & Shah 2015, Sec. III), which is this one.

A left-handed reach is solved as the mirror image (y -> -y) of a right-handed one, so the arm angles
are anatomical: the same values for mirror-image motions of either arm.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.spatial.transform import Rotation

from human_models.data import JOINT_NAMES, N_JOINTS

HandSide = Literal["right", "left"]
Posture = Literal["standing", "seated"]
HAND_SIDES: tuple[str, ...] = ("right", "left")
POSTURES: tuple[str, ...] = ("standing", "seated")

#: Plausible standing heights (m); `BodyModel` rejects anything outside.
HEIGHT_RANGE_M: tuple[float, float] = (1.2, 2.2)

# --- segment length / standing height ------------------------------------------------------------
# Drillis & Contini (1966), "Body segment parameters", as reproduced in D. A. Winter, "Biomechanics
# and Motor Control of Human Movement" (4th ed., 2009), Fig. 4.1 (segment lengths as fractions of
# the standing height H).
_UPPER_ARM = 0.186  # shoulder -> elbow
_FOREARM = 0.146  # elbow -> wrist
_HAND = 0.108  # wrist -> fingertip
_SHOULDER_WIDTH = 0.259  # biacromial breadth
_SHOULDER_HEIGHT = 0.818  # floor -> shoulder, standing
_HIP_HEIGHT = 0.530  # floor -> hip (greater trochanter), standing
_CHIN_HEIGHT = 0.870  # floor -> chin, standing
# Our split of the hand length: the hand joint (palm centre) 40 % of the way from the wrist to the
# fingertip (the palm is ~55-60 % of the hand length; the centre of the palm a bit short of it).
_HAND_JOINT_FRACTION = 0.40
# Our choice: the sternoclavicular (clavicle) joint 3 % of H (~5 cm) lateral of the midline; the
# clavicle segment spans the rest of the shoulder half-width.
_CLAVICLE_MEDIAL = 0.030
# Seated heights, rounded stature ratios of adult anthropometry tables (Pheasant & Haslegrave,
# "Bodyspace", 3rd ed., 2006: popliteal height ~0.25 H gives the seat height; sitting shoulder
# height ~0.34 H above the seat). The hip joint centre ~0.05 H above the seat is our estimate.
_SEAT_HEIGHT = 0.25
_SITTING_SHOULDER = 0.34
_SEATED_HIP_ABOVE_SEAT = 0.05

# --- natural posture (our modelling choices, documented in the report) ---------------------------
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
#: The trunk starts to lean once the upright reach ratio exceeds ``max_reach_ratio - width``.
LEAN_ONSET_WIDTH = 0.10
#: Largest trunk lean (rad); beyond it the trunk translates toward the hand (a step / a slide).
MAX_LEAN_RAD = np.pi / 3
#: Softness (m) of the lean's approach to its limit (`_lean`).
LEAN_SOFT_M = 0.02
#: The trunk leans toward the hand, biased forward by this much (m) so the direction is defined.
LEAN_FORWARD_BIAS_M = 0.25
#: Axial trunk rotation toward the hand for far reaches: a fraction of the rotation that would
#: point the reaching shoulder at the hand, at most `MAX_TWIST_RAD`, fading in with the lean.
TWIST_GAIN = 0.5
MAX_TWIST_RAD = 0.4
# Resting arm in the trunk frame: (upper-arm flexion, abduction, elbow flexion) in rad per posture.
_REST = {"standing": (0.10, 0.08, 0.30), "seated": (0.25, 0.10, 1.35)}

_EPS = 1e-12
_IDX = {name: i for i, name in enumerate(JOINT_NAMES)}
#: Joint index permutation swapping left and right (neck stays).
_SWAP_SIDES = np.array(
    [
        _IDX[n[:-1] + {"l": "r", "r": "l"}[n[-1]]] if n[-2:] in ("_l", "_r") else _IDX[n]
        for n in JOINT_NAMES
    ]
)


@dataclass(frozen=True)
class BodyModel:
    """Anthropometric segment lengths (m) scaled from standing height.

    Lengths are fractions of ``height_m`` from Drillis & Contini (1966) as reproduced in Winter,
    "Biomechanics and Motor Control of Human Movement", Fig. 4.1 (upper arm 0.186, forearm 0.146,
    hand 0.108, shoulder width 0.259, shoulder height 0.818, hip height 0.530, chin 0.870); seated
    heights from rounded "Bodyspace" stature ratios (seat 0.25, sitting shoulder height 0.34).

    Attributes:
        height_m: standing height (m), in `HEIGHT_RANGE_M`.
        hand_side: the reaching hand, ``right`` or ``left``.
        upper_arm_m: shoulder -> elbow.
        forearm_m: elbow -> wrist.
        hand_m: wrist -> hand joint (palm centre).
        fingertip_m: hand joint -> fingertip.
        half_shoulder_width_m: shoulder midpoint (below the neck) -> either shoulder.
        clavicle_m: clavicle joint -> shoulder (along the shoulder line).
        neck_above_shoulder_m: neck joint above the shoulder midpoint.
        shoulder_height_standing_m, shoulder_height_seated_m: floor -> shoulder midpoint.
        hip_height_standing_m, hip_height_seated_m: floor -> hip midpoint (the lean pivot).
    """

    height_m: float = 1.75
    hand_side: HandSide = "right"
    upper_arm_m: float = field(init=False)
    forearm_m: float = field(init=False)
    hand_m: float = field(init=False)
    fingertip_m: float = field(init=False)
    half_shoulder_width_m: float = field(init=False)
    clavicle_m: float = field(init=False)
    neck_above_shoulder_m: float = field(init=False)
    shoulder_height_standing_m: float = field(init=False)
    shoulder_height_seated_m: float = field(init=False)
    hip_height_standing_m: float = field(init=False)
    hip_height_seated_m: float = field(init=False)

    def __post_init__(self) -> None:
        h = float(self.height_m)
        lo, hi = HEIGHT_RANGE_M
        if not np.isfinite(h) or not lo <= h <= hi:
            raise ValueError(f"height_m must be a standing height in [{lo}, {hi}] m, got {h!r}")
        if self.hand_side not in HAND_SIDES:
            raise ValueError(f"hand_side must be one of {HAND_SIDES}, got {self.hand_side!r}")
        derived = {
            "height_m": h,
            "upper_arm_m": _UPPER_ARM * h,
            "forearm_m": _FOREARM * h,
            "hand_m": _HAND_JOINT_FRACTION * _HAND * h,
            "fingertip_m": (1.0 - _HAND_JOINT_FRACTION) * _HAND * h,
            "half_shoulder_width_m": 0.5 * _SHOULDER_WIDTH * h,
            "clavicle_m": (0.5 * _SHOULDER_WIDTH - _CLAVICLE_MEDIAL) * h,
            # the neck joint halfway between the shoulder line and the chin
            "neck_above_shoulder_m": 0.5 * (_CHIN_HEIGHT - _SHOULDER_HEIGHT) * h,
            "shoulder_height_standing_m": _SHOULDER_HEIGHT * h,
            "shoulder_height_seated_m": (_SEAT_HEIGHT + _SITTING_SHOULDER) * h,
            "hip_height_standing_m": _HIP_HEIGHT * h,
            "hip_height_seated_m": (_SEAT_HEIGHT + _SEATED_HIP_ABOVE_SEAT) * h,
        }
        for name, value in derived.items():
            object.__setattr__(self, name, float(value))

    @classmethod
    def from_height(cls, height_m: float, hand_side: HandSide = "right") -> BodyModel:
        """A body of standing height `height_m` (m), segment lengths from Drillis & Contini (1966)
        as reproduced in Winter's "Biomechanics and Motor Control of Human Movement", Fig. 4.1.

        Raises:
            ValueError: height outside `HEIGHT_RANGE_M` or an unknown `hand_side`.
        """
        return cls(height_m=height_m, hand_side=hand_side)

    @property
    def arm_length_m(self) -> float:
        """Shoulder -> hand joint with the arm straight: upper arm + forearm + hand_m (m)."""
        return self.upper_arm_m + self.forearm_m + self.hand_m

    def shoulder_height_m(self, posture: Posture) -> float:
        """Floor -> shoulder midpoint (m) for ``standing`` or ``seated``, trunk upright."""
        _check_posture(posture)
        return (
            self.shoulder_height_standing_m
            if posture == "standing"
            else (self.shoulder_height_seated_m)
        )

    def hip_height_m(self, posture: Posture) -> float:
        """Floor -> hip midpoint (m), the pivot of the trunk lean."""
        _check_posture(posture)
        return self.hip_height_standing_m if posture == "standing" else self.hip_height_seated_m


@dataclass(frozen=True, eq=False)
class BodyMotion:
    """The upper body along a hand path (T frames).

    Attributes:
        joints: (T, 13, 3) joint positions in metres, world frame, order `JOINT_NAMES`.
        arm_angles: (T, 6) reaching arm's angles in radians, order `ARM_ANGLE_NAMES`: shoulder roll
            (abduction), pitch (flexion), yaw (axial rotation) of the upper arm in the trunk frame
            (zero = hanging down, elbow bending forward); elbow flexion (0 = straight, in [0, π]);
            hand roll (pronation about the forearm) and pitch (wrist flexion) relative to the
            forearm. Anatomical: the same for mirror-image motions of the left and right arm.
        trunk_lean_rad: (T,) trunk flexion about the hips, from upright (≥ 0), toward the hand.
        reach_ratio: (T,) |shoulder -> hand joint| / arm length, after the lean (≤ max ratio).
        shoulder_elevation_rad: (T,) angle between the reaching upper arm and straight down
            (gravity), in [0, π].
        trunk_twist_rad: (T,) axial trunk rotation about the vertical toward the hand (positive =
            the reaching shoulder forward), applied before the lean.
    """

    joints: np.ndarray
    arm_angles: np.ndarray
    trunk_lean_rad: np.ndarray
    reach_ratio: np.ndarray
    shoulder_elevation_rad: np.ndarray
    trunk_twist_rad: np.ndarray | None = None

    def __repr__(self) -> str:
        return (
            f"BodyMotion(T={self.joints.shape[0]}, joints={self.joints.shape}, "
            f"max_lean_rad={float(np.max(self.trunk_lean_rad, initial=0.0)):.3f}, "
            f"max_reach_ratio={float(np.max(self.reach_ratio, initial=0.0)):.3f})"
        )


def _check_posture(posture: str) -> None:
    if posture not in POSTURES:
        raise ValueError(f"posture must be one of {POSTURES}, got {posture!r}")


def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Row-wise unit vectors of (..., 3) `v`; `fallback` (broadcastable) where |v| ~ 0."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    fb = np.broadcast_to(fallback, v.shape)
    return np.where(n > 1e-9, v / np.maximum(n, _EPS), fb)


def _cross(a: np.ndarray | list[float], b: np.ndarray | list[float]) -> np.ndarray:
    """Cross product over the last axis (broadcasting), cheaper than `np.cross` for (T, 3)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...i,...i->...", a, b)


def _rodrigues(k: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations by `theta` (T,) about unit axes `k` (T, 3)."""
    kx, ky, kz = k[:, 0], k[:, 1], k[:, 2]
    z = np.zeros_like(kx)
    K = np.stack([z, -kz, ky, kz, z, -kx, -ky, kx, z], axis=-1).reshape(-1, 3, 3)
    s, c = np.sin(theta)[:, None, None], np.cos(theta)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def _rot_y(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


#: Upper-arm frame at the reference posture (columns in the trunk frame): x along the upper arm
#: (down), y the elbow's flexion axis (pointing right, so that flexions are positive), z = x × y
#: (backward). Shoulder angles are intrinsic Y-Z-X Euler angles from it.
_ARM_REST_FRAME = np.array([[0.0, 0.0, -1.0], [0.0, -1.0, 0.0], [-1.0, 0.0, 0.0]])


def _trunk_offsets(body: BodyModel, shoulder_h: float) -> np.ndarray:
    """(13, 3) upright joint positions in the person frame for the trunk joints (others zero)."""
    off = np.zeros((N_JOINTS, 3))
    mid = np.array([0.0, 0.0, shoulder_h])
    off[_IDX["neck"]] = mid + np.array([0.0, 0.0, body.neck_above_shoulder_m])
    medial = body.half_shoulder_width_m - body.clavicle_m
    for side, sign in (("l", 1.0), ("r", -1.0)):
        off[_IDX[f"clavicle_{side}"]] = mid + np.array([0.0, sign * medial, 0.0])
        off[_IDX[f"shoulder_{side}"]] = mid + np.array(
            [0.0, sign * body.half_shoulder_width_m, 0.0]
        )
    return off


@functools.lru_cache(maxsize=256)
def _rest_arm(body: BodyModel, posture: str) -> np.ndarray:
    """(4, 3) resting left arm (elbow, wrist, hand, fingertip) relative to its shoulder, trunk
    frame: hanging down and a little forward/outward, elbow slightly bent (forearm on the lap or
    the table edge when seated)."""
    flex, abd, elbow = _REST[posture]
    # upper arm: down, rotated forward by `flex` and outward (to +y for the left arm) by `abd`
    upper = np.array([np.sin(flex) * np.cos(abd), np.sin(abd), -np.cos(flex) * np.cos(abd)])
    # forearm: the upper arm rotated forward by `elbow` about the flexion axis (left, mostly)
    axis = _unit(_cross(upper, [1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0]))
    axis = axis if axis[1] > 0 else -axis
    fore = _rodrigues(axis[None], np.array([-elbow]))[0] @ upper
    # inward a little (toward the body midline, -y for the left arm)
    fore = _unit(fore + np.array([0.0, -0.15, 0.0]), fore)
    hand_dir = _unit(fore + np.array([0.0, 0.0, -0.25]), fore)
    elbow_p = body.upper_arm_m * upper
    wrist_p = elbow_p + body.forearm_m * fore
    hand_p = wrist_p + body.hand_m * hand_dir
    tip_p = hand_p + body.fingertip_m * _unit(hand_dir + np.array([0.0, 0.0, -0.3]), hand_dir)
    out = np.stack([elbow_p, wrist_p, hand_p, tip_p])
    out.setflags(write=False)
    return out


def _smooth_cap(x: np.ndarray, onset: np.ndarray | float, cap: np.ndarray | float) -> np.ndarray:
    """Identity below `onset`, then ``onset + w·tanh((x - onset)/w)`` with ``w = cap - onset``:
    C¹, increasing, and below `cap`."""
    w = np.maximum(np.asarray(cap) - onset, _EPS)
    return np.where(x > onset, onset + w * np.tanh((x - onset) / w), x)


def _lean(
    p: np.ndarray, shoulder0: np.ndarray, hip: np.ndarray, arm_len: float, max_ratio: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Trunk motion per frame: rotations (T, 3, 3) about the hip, translations (T, 3), lean and
    twist angles (T,), all in the person frame for a right-handed reach.

    The desired reach ratio is a C¹ saturation of the upright one (`_smooth_cap`: equal below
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
    rho = _smooth_cap(rho0, onset, max_ratio)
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
    twist = _rodrigues(np.broadcast_to(up, (t, 3)), psi)
    v = np.einsum("tij,j->ti", twist, shoulder0 - hip)
    # lean direction: horizontal, toward the hand, biased forward
    dirn = _unit(q * [1.0, 1.0, 0.0] + [LEAN_FORWARD_BIAS_M, 0.0, 0.0], np.array([1.0, 0, 0]))
    k = _cross(up, dirn)  # unit: dirn is horizontal
    kv, kq = _dot(k, v), _dot(k, q)
    a = _dot(q, q) + _dot(v, v) - 2.0 * kv * kq
    b = -2.0 * (_dot(q, v) - kv * kq)
    c = -2.0 * _dot(q, _cross(k, v))
    amp = np.maximum(np.hypot(b, c), _EPS)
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
    rot = _rodrigues(k, theta) @ twist
    shoulder = hip + np.einsum("tij,j->ti", rot, shoulder0 - hip)
    gap = p - shoulder
    dist = np.linalg.norm(gap, axis=1)
    excess = np.maximum(dist - rho * arm_len, 0.0)
    shift = excess[:, None] * gap / np.maximum(dist, _EPS)[:, None]
    return rot, shift, theta, psi


def _turn(a: np.ndarray, b: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Unit vectors at `angle` (T,) from unit `a` (T, 3), turned toward unit `b` (T, 3)."""
    perp = b - _dot(a, b)[:, None] * a
    perp = _unit(perp, _unit(_cross(a, [0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])))
    return np.cos(angle)[:, None] * a + np.sin(angle)[:, None] * perp


def _hand_direction(
    d_nat: np.ndarray, e_sp: np.ndarray, dist: np.ndarray, upper: float, fore: float, h: float
) -> np.ndarray:
    """The hand segment's direction d: `d_nat`, turned toward the shoulder -> hand line `e_sp` as
    far as the wrist W = P - h·d needs to stay reachable: |W - S| <= c·(U + F) iff
    cos∠(d, e_sp) >= κ (c = `WRIST_REACH_FRACTION`, smooth cap), and |W - S| >= 1.02·|U - F|
    (hard floor, reached only with the hand at the shoulder) so the triangle never degenerates."""
    dd = np.maximum(dist, _EPS)
    kappa = (dist**2 + h**2 - (WRIST_REACH_FRACTION * (upper + fore)) ** 2) / (2.0 * dd * h)
    alpha_max = np.arccos(np.clip(kappa, -1.0, 1.0))
    kappa_in = (dist**2 + h**2 - (1.02 * abs(upper - fore)) ** 2) / (2.0 * dd * h)
    alpha_min = np.arccos(np.clip(kappa_in, -1.0, 1.0))
    alpha_nat = np.arccos(np.clip(_dot(d_nat, e_sp), -1.0, 1.0))
    alpha = np.maximum(_smooth_cap(alpha_nat, 0.75 * alpha_max, alpha_max), alpha_min)
    return _turn(e_sp, d_nat, alpha)


def _two_link(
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
    down = np.array([0.0, 0.0, -1.0])
    sw = wrist - s
    d_sw = np.linalg.norm(sw, axis=1)
    n_sw = _unit(sw, fallback)
    cos_sh = (upper**2 + d_sw**2 - fore**2) / (2.0 * upper * np.maximum(d_sw, _EPS))
    cos_sh = np.clip(cos_sh, -1.0, 1.0)
    sin_sh = np.sqrt(1.0 - cos_sh**2)
    # swivel basis: e1 "below" (fallback only where the arm points along `ref`, down-back, or
    # opposite it, never while reaching), e2 outward (-y for the right arm reaching forward)
    e1 = _unit(ref - _dot(ref, n_sw)[:, None] * n_sw, _unit(_cross(n_sw, [0.0, 1.0, 0.0]), down))
    e2 = _cross(e1, n_sw)
    s_dir = np.cos(swivel) * e1 + np.sin(swivel) * e2
    elbow = s + upper * (cos_sh[:, None] * n_sw + sin_sh[:, None] * s_dir)
    # (the triangle is never degenerate, see `_hand_direction`: |wrist - elbow| = forearm)
    x_f = _unit(wrist - elbow, n_sw)
    return elbow, n_sw, x_f, s_dir


def _euler_unwrapped(mats: np.ndarray, seq: str) -> np.ndarray:
    ang = Rotation.from_matrix(mats).as_euler(seq)
    return np.unwrap(ang, axis=0)


def skeleton_from_hand(
    hand: np.ndarray,
    body: BodyModel,
    base: np.ndarray,
    *,
    posture: Posture,
    yaw_rad: float = 0.0,
    elbow_habit_rad: float = 0.0,
    max_reach_ratio: float = 0.92,
) -> BodyMotion:
    """Inverse kinematics of the reaching arm along a hand path, then forward kinematics to the
    13-joint skeleton.

    Args:
        hand: (T, 3) hand-joint (palm centre) positions, metres, world frame; finite.
        body: segment lengths and the reaching side (``body.hand_side``).
        base: (3,) floor point below the upright shoulder midpoint, world frame.
        posture: ``standing`` or ``seated`` (shoulder and hip heights).
        yaw_rad: heading of the person about z (0 = facing +x).
        elbow_habit_rad: per-subject offset of the elbow swivel about the shoulder-wrist line
            (positive = elbow further outward).
        max_reach_ratio: largest |shoulder -> hand| / arm length, in (0, 1]; the trunk leans (and,
            beyond `MAX_LEAN_RAD`, translates) so that the reach ratio stays at or below it.

    Returns:
        `BodyMotion`; ``joints[:, hand index of body.hand_side]`` equals `hand` exactly and every
        segment length is constant along the path.

    Posture choices: the hand segment continues the shoulder -> hand direction pitched toward the
    table (a blend with "down" fading out as the arm stretches); the elbow lies on the circle of
    the two-link solution, swivelled `ELBOW_SWIVEL_OUT_RAD` (+ `elbow_habit_rad`) outward from
    "below" the shoulder-wrist line; the non-reaching arm rests rigidly with the trunk.
    """
    hand_w = np.asarray(hand, dtype=np.float64)
    if hand_w.ndim != 2 or hand_w.shape[1] != 3 or hand_w.shape[0] == 0:
        raise ValueError(f"hand must have shape (T, 3) with T >= 1, got {hand_w.shape}")
    if not np.all(np.isfinite(hand_w)):
        raise ValueError("hand must be finite (fill or drop NaN frames before the IK)")
    base_w = np.asarray(base, dtype=np.float64).reshape(-1)
    if base_w.shape != (3,) or not np.all(np.isfinite(base_w)):
        raise ValueError(f"base must be a finite (3,) floor point, got {np.asarray(base)!r}")
    _check_posture(posture)
    if not np.isfinite(yaw_rad) or not np.isfinite(elbow_habit_rad):
        raise ValueError("yaw_rad and elbow_habit_rad must be finite")
    if not 0.0 < max_reach_ratio <= 1.0:
        raise ValueError(f"max_reach_ratio must be in (0, 1], got {max_reach_ratio}")
    if not isinstance(body, BodyModel):
        raise TypeError(f"body must be a BodyModel, got {type(body).__name__}")

    left = body.hand_side == "left"
    yaw_m = _rot_z(float(yaw_rad))
    # person frame (x forward, y left, z up); a left reach is solved mirrored as a right one
    mirror = np.array([1.0, -1.0 if left else 1.0, 1.0])
    p = ((hand_w - base_w) @ yaw_m) * mirror

    sh_h = body.shoulder_height_m(posture)
    hip = np.array([0.0, 0.0, body.hip_height_m(posture)])
    trunk0 = _trunk_offsets(body, sh_h)
    shoulder0 = trunk0[_IDX["shoulder_r"]]
    upper, fore, hand_len = body.upper_arm_m, body.forearm_m, body.hand_m
    arm_len = body.arm_length_m

    rot, shift, lean, twist = _lean(p, shoulder0, hip, arm_len, float(max_reach_ratio))
    # trunk joints: rigid with the trunk (rotation about the hip, then the fallback translation)
    trunk = hip + np.einsum("tij,nj->tni", rot, trunk0 - hip) + shift[:, None, :]
    s = trunk[:, _IDX["shoulder_r"]]

    # --- reaching (right, in the solved frame) arm ---
    down = np.array([0.0, 0.0, -1.0])
    sp = p - s
    dist = np.linalg.norm(sp, axis=1)
    e_sp = _unit(sp, down)
    # natural hand direction: horizontal from the shoulder toward the hand, pitched down a little
    fwd = _unit(rot[:, :, 0] * [1.0, 1.0, 0.0], np.array([1.0, 0.0, 0.0]))
    horiz = _unit(sp * [1.0, 1.0, 0.0] + 0.15 * fwd, fwd)
    d_nat = np.cos(HAND_PITCH_DOWN_RAD) * horiz + np.sin(HAND_PITCH_DOWN_RAD) * down
    swivel = ELBOW_SWIVEL_OUT_RAD + float(elbow_habit_rad)
    ref = np.sin(SWIVEL_REF_BACK_RAD) * -fwd + np.cos(SWIVEL_REF_BACK_RAD) * down
    # pass 1: the natural hand direction gives a forearm; pass 2: the hand turns toward that
    # forearm where the wrist would flex more than WRIST_FLEX_MAX_RAD (a smooth cap)
    d_hand = _hand_direction(d_nat, e_sp, dist, upper, fore, hand_len)
    _, _, x_f1, _ = _two_link(s, p - hand_len * d_hand, upper, fore, ref, swivel, e_sp)
    flex1 = np.arccos(np.clip(_dot(d_nat, x_f1), -1.0, 1.0))
    keep = _smooth_cap(flex1, 0.6 * WRIST_FLEX_MAX_RAD, WRIST_FLEX_MAX_RAD)
    d_nat2 = _turn(x_f1, d_nat, keep)  # at `keep` from the forearm, toward the natural direction
    d_hand = _hand_direction(d_nat2, e_sp, dist, upper, fore, hand_len)
    wrist = p - hand_len * d_hand
    elbow, n_sw, x_f, s_dir = _two_link(s, wrist, upper, fore, ref, swivel, e_sp)
    x_u = (elbow - s) / upper
    # hand segment, palm and fingertip
    k_e = _cross(n_sw, s_dir)  # elbow flexion axis (left for a forward reach): unit
    z_f = _cross(x_f, k_e)
    trunk_up = rot[:, :, 2]
    back = trunk_up + 0.5 * z_f  # back of the hand: up; the forearm's dorsal side breaks ties
    z_h = _unit(back - _dot(back, d_hand)[:, None] * d_hand, z_f)
    tip = p + body.fingertip_m * _unit(d_hand - FINGER_CURL * z_h, d_hand)

    # --- angles ---
    rt = rot  # trunk frame columns in the person frame
    y_u = -k_e  # ⊥ x_u (the elbow plane contains n_sw and s_dir); right: flexions positive
    r_upper = np.stack([x_u, y_u, _cross(x_u, y_u)], axis=-1)
    q_sh = _ARM_REST_FRAME.T @ np.swapaxes(rt, 1, 2) @ r_upper
    pitch_sh, roll_sh, yaw_sh = _euler_unwrapped(q_sh, "YZX").T
    y_f = k_e  # forearm frame: z_f = x_f × k_e is the dorsal side (up for a palm-down reach)
    r_fore = np.stack([x_f, y_f, _cross(x_f, y_f)], axis=-1)
    r_hand = np.stack([d_hand, _cross(z_h, d_hand), z_h], axis=-1)
    q_hand = np.swapaxes(r_fore, 1, 2) @ r_hand
    roll_h, pitch_h, _dev = _euler_unwrapped(q_hand, "XYZ").T
    elbow_flex = np.arccos(np.clip(_dot(x_u, x_f), -1.0, 1.0))
    arm_angles = np.stack([roll_sh, pitch_sh, yaw_sh, elbow_flex, roll_h, pitch_h], axis=1)
    elevation = np.arccos(np.clip(_dot(x_u, down), -1.0, 1.0))

    # --- assemble in the solved (right-handed) person frame ---
    joints = trunk.copy()
    joints[:, _IDX["elbow_r"]] = elbow
    joints[:, _IDX["wrist_r"]] = elbow + fore * x_f
    joints[:, _IDX["hand_r"]] = p
    joints[:, _IDX["fingertip_r"]] = tip
    # the resting arm is the left one in the solved frame
    rest = np.einsum("tij,nj->tni", rot, _rest_arm(body, posture))
    rest_w = rest + trunk[:, _IDX["shoulder_l"]][:, None, :]
    for k, name in enumerate(("elbow_l", "wrist_l", "hand_l", "fingertip_l")):
        joints[:, _IDX[name]] = rest_w[:, k]
    if left:  # mirror back and swap the sides
        joints = joints * mirror
        joints = joints[:, _SWAP_SIDES]
    joints = joints @ yaw_m.T + base_w
    hand_idx = _IDX["hand_l" if left else "hand_r"]
    joints[:, hand_idx] = hand_w  # exactly the input
    reach = np.linalg.norm(p - s, axis=1) / arm_len
    out = BodyMotion(
        joints=joints,
        arm_angles=arm_angles,
        trunk_lean_rad=lean,
        reach_ratio=reach,
        shoulder_elevation_rad=elevation,
        trunk_twist_rad=twist,
    )
    return out
