"""Anthropometry: segment lengths and shoulder/hip heights of a person from standing height."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from human_models.data import JOINT_NAMES

HandSide = Literal["right", "left"]
Posture = Literal["standing", "seated"]
HAND_SIDES: tuple[str, ...] = ("right", "left")
POSTURES: tuple[str, ...] = ("standing", "seated")

#: Plausible standing heights (m); `BodyModel` rejects anything outside.
HEIGHT_RANGE_M: tuple[float, float] = (1.2, 2.2)

#: Joint name -> index in `JOINT_NAMES`.
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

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


def check_posture(posture: str) -> None:
    """Raises `ValueError` unless `posture` is one of `POSTURES`."""
    if posture not in POSTURES:
        raise ValueError(f"posture must be one of {POSTURES}, got {posture!r}")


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
        check_posture(posture)
        if posture == "standing":
            return self.shoulder_height_standing_m
        return self.shoulder_height_seated_m

    def hip_height_m(self, posture: Posture) -> float:
        """Floor -> hip midpoint (m), the pivot of the trunk lean."""
        check_posture(posture)
        return self.hip_height_standing_m if posture == "standing" else self.hip_height_seated_m
