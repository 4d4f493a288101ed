"""What every reader of a recorded file returns: reaches with their labels still as in the file."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

Units = Literal["m", "cm", "mm"]
UNITS: tuple[str, ...] = ("m", "cm", "mm")
#: Metres per unit of length.
SCALE_TO_M: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001}


@dataclass(frozen=True, eq=False)
class RawReach:
    """One reach as read from a file: positions in metres, times in seconds on the file's clock.

    Attributes:
        rid: reach id (the CSV ``trajectory`` cell, ``<stem>:<k>`` for C3D).
        where: where its target label was read (for errors), e.g. ``"line 2, column 'target'"``.
        target: target label as written (an index or a name; resolved against a layout later).
        start: start index, -1 for a free start.
        subject: subject id.
        t: (T,) seconds.
        hand: (T, 3) metres; NaN rows are dropouts.
        joints: (T, 13, 3) metres, or None.
        arm_angles: (T, 6) radians, or None.
    """

    rid: str
    where: str
    target: str
    start: int
    subject: str
    t: np.ndarray
    hand: np.ndarray
    joints: np.ndarray | None = None
    arm_angles: np.ndarray | None = None
