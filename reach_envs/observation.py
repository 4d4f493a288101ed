"""`ObservationBuilder`: the env's observation space and the observation of each step.

Values are float32, world frame, metres and radians, clipped to the space's bounds (±10 m for
positions). The hand window keeps the last W observed hand frames (after the reach's last frame:
the last W of the reach); a dropout (NaN frame) repeats the last valid one (before any: the
layout's nominal start) and is flagged in ``hand_valid``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from human_models.data import N_JOINTS
from reach_envs.robot import PANDA_MAX_VELOCITY, PandaRobot

#: Bound (m) of observed positions.
POSITION_BOUND_M = 10.0


class ObservationBuilder:
    """Observation space and per-step observation of an env with K targets.

    Args:
        n_targets: K.
        window: W, hand frames in the observation.
        with_joints: observe the skeleton (``joints``).
        robot: the robot whose joint state is observed.
        flatten: observations are the Dict's values concatenated in key order (a ``Box``).
    """

    def __init__(
        self, n_targets: int, window: int, with_joints: bool, robot: PandaRobot, flatten: bool
    ) -> None:
        self.window, self.with_joints, self.flatten = window, with_joints, flatten
        self.robot = robot
        big = np.float32(POSITION_BOUND_M)
        obs: dict[str, spaces.Space[Any]] = {
            "commitment": spaces.Box(0.0, 1.0, (n_targets + 1,), np.float32),
            "elapsed": spaces.Box(0.0, 1.0, (1,), np.float32),
            "hand": spaces.Box(-big, big, (window, 3), np.float32),
            "hand_valid": spaces.Box(0.0, 1.0, (window,), np.float32),
        }
        if with_joints:
            obs["joints"] = spaces.Box(-big, big, (N_JOINTS, 3), np.float32)
        obs["robot_q"] = spaces.Box(robot.lower.astype(np.float32), robot.upper.astype(np.float32))
        vmax = PANDA_MAX_VELOCITY.astype(np.float32)
        obs["robot_qd"] = spaces.Box(-vmax, vmax)
        #: the Dict space (also when `flatten`)
        self.dict_space = spaces.Dict(obs)
        self._keys = tuple(self.dict_space.spaces)
        self.space = spaces.flatten_space(self.dict_space) if flatten else self.dict_space
        self._hand = np.zeros((window, 3), np.float32)
        self._valid = np.zeros(window, np.float32)
        self._joints = np.zeros((N_JOINTS, 3), np.float32)
        self._commitment = np.zeros(n_targets + 1, np.float32)
        self._robot_version = -1  # cache of the robot's joint state (`PandaRobot.pose_version`)
        self._robot_q32 = self._robot_qd32 = np.zeros(0, np.float32)

    def reset(self, start_fill: np.ndarray, joints0: np.ndarray) -> None:
        """A new episode: no commitment, the window filled with `start_fill` (3,) m (flagged
        invalid), the skeleton with `joints0` (13, 3) m."""
        self._hand[:] = start_fill
        self._valid[:] = 0.0
        self._joints[:] = joints0
        self._commitment[:] = 0.0
        self._commitment[0] = 1.0

    def commit(self, action: int) -> None:
        """The commitment is now action `action` (1 + target index)."""
        self._commitment[:] = 0.0
        self._commitment[action] = 1.0

    def receive(self, frames: dict[str, np.ndarray]) -> None:
        """Shift the sensor frames of one step (`HumanAgent.deliver`) into the window; the
        placeholders after the reach's last frame (``recorded`` False) are no frames and leave
        the window as it is."""
        if not frames["hand"].shape[0] or not frames["recorded"][0]:
            return
        row = frames["hand"][0]
        hand, valid = self._hand, self._valid
        hand[:-1] = hand[1:]
        valid[:-1] = valid[1:]
        x, y, z = row.tolist()
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            hand[-1] = np.minimum(np.maximum(row, -POSITION_BOUND_M), POSITION_BOUND_M)
            valid[-1] = 1.0
        else:
            valid[-1] = 0.0
        if "joints" in frames:
            j = frames["joints"][0]
            if np.isfinite(j).all():
                self._joints[:] = np.minimum(np.maximum(j, -POSITION_BOUND_M), POSITION_BOUND_M)

    def observe(self, elapsed: float) -> Any:
        """The observation now; `elapsed` in [0, 1] (time since the reach start / time limit)."""
        robot = self.robot
        parts = {
            "commitment": self._commitment.copy(),
            "elapsed": np.array([elapsed], dtype=np.float32),
            "hand": self._hand.copy(),
            "hand_valid": self._valid.copy(),
        }
        if self.with_joints:
            parts["joints"] = self._joints.copy()
        if self._robot_version != robot.pose_version:  # q, qd change only with a write
            # min/max == clip here (finite values, lower <= upper), without clip's overhead
            q = np.minimum(np.maximum(robot.q, robot.lower), robot.upper)
            qd = np.minimum(np.maximum(robot.qd, -PANDA_MAX_VELOCITY), PANDA_MAX_VELOCITY)
            self._robot_q32, self._robot_qd32 = q.astype(np.float32), qd.astype(np.float32)
            self._robot_version = robot.pose_version
        parts["robot_q"] = self._robot_q32.copy()
        parts["robot_qd"] = self._robot_qd32.copy()
        if self.flatten:
            return np.concatenate([parts[k].ravel() for k in self._keys])
        return parts
