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

The modelling constants live with the step they shape: `human_models.body.model` (anthropometry),
`human_models.body.trunk` (lean, twist, resting arm), `human_models.body.arm` (arm posture).
"""

from human_models.body.model import (
    HAND_SIDES,
    HEIGHT_RANGE_M,
    POSTURES,
    BodyModel,
    HandSide,
    Posture,
)
from human_models.body.skeleton import BodyMotion, skeleton_from_hand

__all__ = [
    "HAND_SIDES",
    "HEIGHT_RANGE_M",
    "POSTURES",
    "BodyModel",
    "BodyMotion",
    "HandSide",
    "Posture",
    "skeleton_from_hand",
]
