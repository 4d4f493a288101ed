"""`CapsuleHuman`: a capsule upper body driven kinematically from the 13-joint skeleton.

Segments (capsules unless noted): torso (pelvis -> neck), shoulder girdle (shoulder L -> R), head
(sphere above the neck), and per arm the upper arm (shoulder -> elbow), forearm (elbow -> wrist)
and hand (wrist -> fingertip). The pelvis is not in the skeleton: it is the hip midpoint straight
above the person's base (floor point under the upright shoulder midpoint) at the body model's hip
height, i.e. the pivot of the trunk lean in `human_models.body`.

All poses are computed for a whole episode at once (`set_motion`) and written through
`PyBulletSim.set_poses` per step (`show`). Metres, world frame, z up.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from human_models.data import JOINT_NAMES
from reach_envs.sim import PyBulletSim

_J = {n: i for i, n in enumerate(JOINT_NAMES)}
PELVIS = -1  # pseudo joint index of the derived pelvis point

#: (segment name, joint a, joint b, radius m, part) — radii of an adult's limbs (~5/4/3.5 cm).
SEGMENTS: tuple[tuple[str, int, int, float, str], ...] = (
    ("torso", PELVIS, _J["neck"], 0.12, "body"),
    ("shoulders", _J["shoulder_l"], _J["shoulder_r"], 0.055, "body"),
    ("upper_arm_l", _J["shoulder_l"], _J["elbow_l"], 0.05, "arm"),
    ("forearm_l", _J["elbow_l"], _J["wrist_l"], 0.04, "arm"),
    ("hand_l", _J["wrist_l"], _J["fingertip_l"], 0.035, "arm"),
    ("upper_arm_r", _J["shoulder_r"], _J["elbow_r"], 0.05, "arm"),
    ("forearm_r", _J["elbow_r"], _J["wrist_r"], 0.04, "arm"),
    ("hand_r", _J["wrist_r"], _J["fingertip_r"], 0.035, "arm"),
)
#: first column of each body (segments: centre 3 + quaternion 4; then the head: 3) in a row of
#: `CapsuleHuman._pose_bits`
_BODY_COLUMNS = np.arange(len(SEGMENTS) + 1) * 7
_NO_ROTATION = (0.0, 0.0, 0.0, 1.0)
HEAD_RADIUS_M = 0.10
HEAD_ABOVE_NECK_M = 0.13
_SKIN = (0.93, 0.76, 0.62, 1.0)
_SHIRT = (0.20, 0.45, 0.80, 1.0)
#: Hip height / neck height of an upright standing adult (Drillis & Contini via Winter Fig. 4.1:
#: hip 0.530 H, neck ≈ 0.844 H), used when the body model is unknown (recorded data).
_HIP_OVER_NECK_STANDING = 0.530 / 0.844
_SEATED_NECK_ABOVE_HIP_M = 0.62


def _quat_z_to(d: np.ndarray) -> np.ndarray:
    """(..., 4) quaternions (x, y, z, w) rotating +z onto the unit vectors `d` (..., 3)."""
    cross = np.stack([-d[..., 1], d[..., 0], np.zeros(d.shape[:-1])], axis=-1)  # z × d
    w = 1.0 + d[..., 2]
    q = np.concatenate([cross, w[..., None]], axis=-1)
    flip = w < 1e-9  # d = -z: rotate π about x
    q[flip] = (1.0, 0.0, 0.0, 0.0)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def pelvis_point(
    joints0: np.ndarray,
    base: np.ndarray,
    posture: Literal["standing", "seated"],
    hip_height_m: float | None = None,
) -> np.ndarray:
    """(3,) pelvis (hip midpoint) in metres: above `base` at `hip_height_m`, or, when that is
    unknown, at the hip/neck height ratio of an adult below the upright neck of frame `joints0`."""
    if hip_height_m is None:
        neck_z = float(joints0[_J["neck"], 2])
        hip_height_m = (
            _HIP_OVER_NECK_STANDING * neck_z
            if posture == "standing"
            else neck_z - _SEATED_NECK_ABOVE_HIP_M
        )
    return np.array([float(base[0]), float(base[1]), float(hip_height_m)])


class CapsuleHuman:
    """The capsule body in a `PyBulletSim`; body names are ``human/<set>/<segment>``."""

    def __init__(self, sim: PyBulletSim) -> None:
        self.sim = sim
        self._lengths = np.zeros(len(SEGMENTS))
        self._key: tuple[float, ...] | None = None
        self._uids: list[int] = []
        self._sets: dict[tuple[float, ...], list[int]] = {}
        self._poses: list[list[tuple[list[float], list[float]]]] = []
        self._head_pos: list[list[float]] = []
        self._shown = -1  # frame last written by `show` (-1: none / stale)
        #: unique ids of the arm and hand capsules of the active set
        self.arm_uids: tuple[int, ...] = ()
        #: the reaching arm (hand, forearm, upper arm) of the current episode (`set_motion`)
        self.reaching_uids: tuple[int, ...] = ()
        #: the arm capsules not in `reaching_uids`, in the order of `arm_uids`
        self.other_arm_uids: tuple[int, ...] = ()
        self._build(np.array([0.45, 0.32, 0.30, 0.27, 0.19, 0.30, 0.27, 0.19]))
        self.sim.create_shape(
            "human/head", "sphere", (HEAD_RADIUS_M,), (0.0, 0.0, -5.0), rgba=_SKIN
        )
        self._head_uid = self.sim.body("human/head")

    def _build(self, lengths: np.ndarray) -> None:
        """Activate the capsule set of these segment lengths (cm-rounded), creating it once.

        Sets of other subjects are parked below the floor; distance queries only ever address the
        active set. Creating bodies is the slow part of a reset, so each set is built only once.
        """
        key = tuple(np.round(np.asarray(lengths, dtype=np.float64), 2).tolist())
        if key == self._key:
            return
        if self._uids:  # park the previous set out of the way
            self.sim.set_poses(self._uids, [((0.0, 0.0, -5.0), (0, 0, 0, 1))] * len(self._uids))
        if key not in self._sets:
            n = len(self._sets)
            uids = []
            for (name, _, _, radius, part), length in zip(SEGMENTS, key, strict=True):
                rgba = _SKIN if part == "arm" else _SHIRT
                uids.append(
                    self.sim.create_shape(
                        f"human/{n}/{name}",
                        "capsule",
                        (radius, max(float(length), 1e-3)),
                        (0.0, 0.0, -5.0),
                        rgba=rgba,
                    )
                )
            self._sets[key] = uids
        self._key = key
        self._shown = -1
        self._uids = self._sets[key]
        self._lengths = np.array(key)
        self.arm_uids = tuple(u for u, s in zip(self._uids, SEGMENTS, strict=True) if s[4] == "arm")

    def set_motion(
        self, joints: np.ndarray, pelvis: np.ndarray, hand_side: str = "right", start: int = 0
    ) -> None:
        """Precompute segment poses for frames ``start..`` of `joints` (T, 13, 3) m.

        Frames before `start` keep the poses computed earlier (used when the reach re-targets
        mid-episode); capsule lengths are fixed at the first call of an episode (``start == 0``).
        """
        joints = np.asarray(joints, dtype=np.float64)
        t_n = joints.shape[0]
        ext = np.concatenate([joints, np.broadcast_to(pelvis, (t_n, 1, 3))], axis=1)
        a = ext[:, [s[1] for s in SEGMENTS]]
        b = ext[:, [s[2] for s in SEGMENTS]]
        d = b - a
        length = np.linalg.norm(d, axis=-1)
        if start == 0:
            med = np.round(np.median(length, axis=0), 2)
            if med.shape != self._lengths.shape or np.any(np.abs(med - self._lengths) > 0.005):
                self._build(med)
        unit = d / np.maximum(length, 1e-9)[..., None]
        center = 0.5 * (a + b)
        quat = _quat_z_to(unit)
        centers, quats = center.tolist(), quat.tolist()
        poses = [list(zip(c, q, strict=True)) for c, q in zip(centers, quats, strict=True)]
        up = joints[:, _J["neck"]] - pelvis
        up /= np.maximum(np.linalg.norm(up, axis=-1, keepdims=True), 1e-9)
        head_arr = joints[:, _J["neck"]] + HEAD_ABOVE_NECK_M * up
        head = head_arr.tolist()
        # every frame's body poses as raw bits: `show` skips bodies that a frame leaves unchanged
        bits = np.concatenate([center, quat], axis=-1).reshape(t_n, -1)
        bits = np.concatenate([bits, head_arr], axis=1).view(np.int64)
        if start == 0:
            self._poses, self._head_pos, self._pose_bits = poses, head, bits
        else:
            self._poses = self._poses[:start] + poses[start:]
            self._head_pos = self._head_pos[:start] + head[start:]
            self._pose_bits = np.concatenate([self._pose_bits[:start], bits[start:]])
        moved = self._pose_bits[1:] != self._pose_bits[:-1]
        #: per frame t >= 1: which bodies (segments, then the head) differ from frame t - 1
        self._changed: list[list[bool] | None] = [
            None,
            *(np.add.reduceat(moved, _BODY_COLUMNS, axis=1) > 0).tolist(),
        ]
        self._shown = -1
        side = "r" if hand_side == "right" else "l"
        self.reaching_uids = tuple(
            u
            for u, s in zip(self._uids, SEGMENTS, strict=True)
            if s[0] in (f"hand_{side}", f"forearm_{side}", f"upper_arm_{side}")
        )
        self.other_arm_uids = tuple(u for u in self.arm_uids if u not in self.reaching_uids)

    @property
    def body_uids(self) -> tuple[int, ...]:
        """Unique ids of the active set's segment bodies (in `SEGMENTS` order), then the head."""
        return (*self._uids, self._head_uid)

    @property
    def shown_frame(self) -> int:
        """Frame index last written by `show`, or -1 if the bodies may differ from every frame
        (nothing shown yet, or the motion / capsule set changed since)."""
        return self._shown

    def show(self, frame: int) -> None:
        """Put the body at precomputed frame `frame` (clamped to the last one).

        Only bodies whose pose differs (bit for bit) from the shown frame are written; nothing
        when that frame is already shown (e.g. while the person holds the final pose).
        """
        frame = min(frame, len(self._poses) - 1)
        if frame == self._shown:
            return
        sim = self.sim
        if self._shown >= 0 and frame == self._shown + 1:  # only the bodies that moved
            changed = self._changed[frame]  # segments, then the head (one more than `_uids`)
            assert changed is not None  # frame >= 1 here
            sim.set_poses(self._uids, self._poses[frame], only=changed)
            if changed[-1]:
                sim.set_pose(self._head_uid, self._head_pos[frame], _NO_ROTATION)
        else:
            sim.set_poses(self._uids, self._poses[frame])
            sim.set_pose(self._head_uid, self._head_pos[frame], _NO_ROTATION)
        self._shown = frame
