"""The 13-joint upper body along a hand path (`skeleton_from_hand`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from human_models.body.arm import ELBOW_SWIVEL_OUT_RAD, ArmPose, arm_angles, reaching_arm
from human_models.body.model import JOINT_INDEX, BodyModel, Posture, check_posture
from human_models.body.trunk import lean, rest_arm, trunk_offsets
from human_models.body.vectors import rot_z
from human_models.data import JOINT_NAMES


def _other_side(name: str) -> str:
    """The joint of the other body side (``elbow_l`` <-> ``elbow_r``; ``neck`` stays)."""
    return name[:-1] + {"l": "r", "r": "l"}[name[-1]] if name[-2:] in ("_l", "_r") else name


#: Joint index permutation swapping left and right (neck stays).
_SWAP_SIDES = np.array([JOINT_INDEX[_other_side(n)] for n in JOINT_NAMES])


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
    trunk_twist_rad: np.ndarray

    def __repr__(self) -> str:
        return (
            f"BodyMotion(T={self.joints.shape[0]}, joints={self.joints.shape}, "
            f"max_lean_rad={float(np.max(self.trunk_lean_rad, initial=0.0)):.3f}, "
            f"max_reach_ratio={float(np.max(self.reach_ratio, initial=0.0)):.3f})"
        )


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
            beyond `trunk.MAX_LEAN_RAD`, translates) so that the reach ratio stays at or below it.

    Returns:
        `BodyMotion`; ``joints[:, hand index of body.hand_side]`` equals `hand` exactly and every
        segment length is constant along the path.

    Posture choices: the hand segment continues the shoulder -> hand direction pitched toward the
    table (a blend with "down" fading out as the arm stretches); the elbow lies on the circle of
    the two-link solution, swivelled `arm.ELBOW_SWIVEL_OUT_RAD` (+ `elbow_habit_rad`) outward from
    "below" the shoulder-wrist line; the non-reaching arm rests rigidly with the trunk.
    """
    hand_w, base_w = _checked(hand, body, base, posture, yaw_rad, elbow_habit_rad, max_reach_ratio)
    left = body.hand_side == "left"
    yaw_m = rot_z(float(yaw_rad))
    # person frame (x forward, y left, z up); a left reach is solved mirrored as a right one
    mirror = np.array([1.0, -1.0 if left else 1.0, 1.0])
    p = ((hand_w - base_w) @ yaw_m) * mirror
    hip = np.array([0.0, 0.0, body.hip_height_m(posture)])
    trunk0 = trunk_offsets(body, body.shoulder_height_m(posture))
    rot, shift, lean_rad, twist = lean(
        p, trunk0[JOINT_INDEX["shoulder_r"]], hip, body.arm_length_m, float(max_reach_ratio)
    )
    # trunk joints: rigid with the trunk (rotation about the hip, then the fallback translation)
    trunk = hip + np.einsum("tij,nj->tni", rot, trunk0 - hip) + shift[:, None, :]
    s = trunk[:, JOINT_INDEX["shoulder_r"]]
    arm = reaching_arm(p, s, rot, body, ELBOW_SWIVEL_OUT_RAD + float(elbow_habit_rad))
    angles, elevation = arm_angles(rot, arm)
    joints = _solved_joints(trunk, p, rot, arm, body, posture)
    if left:  # mirror back and swap the sides
        joints = joints * mirror
        joints = joints[:, _SWAP_SIDES]
    joints = joints @ yaw_m.T + base_w
    hand_idx = JOINT_INDEX["hand_l" if left else "hand_r"]
    joints[:, hand_idx] = hand_w  # exactly the input
    return BodyMotion(
        joints,
        angles,
        trunk_lean_rad=lean_rad,
        reach_ratio=np.linalg.norm(p - s, axis=1) / body.arm_length_m,
        shoulder_elevation_rad=elevation,
        trunk_twist_rad=twist,
    )


def _checked(
    hand: np.ndarray,
    body: BodyModel,
    base: np.ndarray,
    posture: str,
    yaw_rad: float,
    elbow_habit_rad: float,
    max_reach_ratio: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The hand path (T, 3) and the base point (3,) as float arrays, all arguments checked."""
    hand_w = np.asarray(hand, dtype=np.float64)
    if hand_w.ndim != 2 or hand_w.shape[1] != 3 or hand_w.shape[0] == 0:
        raise ValueError(f"hand must have shape (T, 3) with T >= 1, got {hand_w.shape}")
    if not np.all(np.isfinite(hand_w)):
        raise ValueError("hand must be finite (fill or drop NaN frames before the IK)")
    base_w = np.asarray(base, dtype=np.float64).reshape(-1)
    if base_w.shape != (3,) or not np.all(np.isfinite(base_w)):
        raise ValueError(f"base must be a finite (3,) floor point, got {np.asarray(base)!r}")
    check_posture(posture)
    if not np.isfinite(yaw_rad) or not np.isfinite(elbow_habit_rad):
        raise ValueError("yaw_rad and elbow_habit_rad must be finite")
    if not 0.0 < max_reach_ratio <= 1.0:
        raise ValueError(f"max_reach_ratio must be in (0, 1], got {max_reach_ratio}")
    if not isinstance(body, BodyModel):
        raise TypeError(f"body must be a BodyModel, got {type(body).__name__}")
    return hand_w, base_w


def _solved_joints(
    trunk: np.ndarray, p: np.ndarray, rot: np.ndarray, arm: ArmPose, body: BodyModel, posture: str
) -> np.ndarray:
    """(T, 13, 3) joints in the solved (right-handed) person frame: the trunk joints `trunk`, the
    reaching right arm `arm` to the hand `p`, the left arm resting rigidly with the trunk `rot`."""
    joints = trunk.copy()
    joints[:, JOINT_INDEX["elbow_r"]] = arm.elbow
    joints[:, JOINT_INDEX["wrist_r"]] = arm.elbow + body.forearm_m * arm.x_f
    joints[:, JOINT_INDEX["hand_r"]] = p
    joints[:, JOINT_INDEX["fingertip_r"]] = arm.tip
    rest = np.einsum("tij,nj->tni", rot, rest_arm(body, posture))
    rest_w = rest + trunk[:, JOINT_INDEX["shoulder_l"]][:, None, :]
    for k, name in enumerate(("elbow_l", "wrist_l", "hand_l", "fingertip_l")):
        joints[:, JOINT_INDEX[name]] = rest_w[:, k]
    return joints
