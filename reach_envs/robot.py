"""`PandaRobot`: a kinematic Franka Panda (`pybullet_data`) on ruckig joint trajectories.

A commit turns a goal pose (x, y, z, qx, qy, qz, qw; metres, world frame) into joint goals by
inverse kinematics, and ruckig plans a time-optimal, jerk-limited joint trajectory within the
Panda's published limits. Each env step advances the trajectory by the control period and writes
the joint positions through `PyBulletSim` (no dynamics). A re-commit replans from the current
position, velocity *and* acceleration, so velocity and acceleration stay continuous.
"""

from __future__ import annotations

import numpy as np
from ruckig import InputParameter, Result, Ruckig, Trajectory

from reach_envs.sim import PyBulletSim, Vec

# Franka Emika Panda datasheet, "Robot and interface specifications" (Franka Control Interface
# documentation, "Limits for Panda"): joint-space maxima per joint 1..7.
PANDA_MAX_VELOCITY = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])  # rad/s
PANDA_MAX_ACCELERATION = np.array([15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0])  # rad/s²
PANDA_MAX_JERK = np.array([7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0])  # rad/s³
#: Franka's "ready" configuration (rad), the null-space rest pose of the IK.
PANDA_READY_Q = np.array([0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785])

N_ARM_JOINTS = 7
ARM_JOINTS = tuple(range(N_ARM_JOINTS))
FINGER_JOINTS = (9, 10)
#: Link index of ``panda_grasptarget`` (between the finger tips): the end-effector point.
EE_LINK = 11
#: Finger opening (m per finger) the gripper is held at.
FINGER_OPENING_M = 0.04
_ARM_JOINT_LIST = list(ARM_JOINTS)


def yaw_quaternion(yaw_rad: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation by `yaw_rad` about world z."""
    return (0.0, 0.0, float(np.sin(yaw_rad / 2)), float(np.cos(yaw_rad / 2)))


class PandaRobot:
    """A kinematic Franka Panda with ruckig joint trajectories.

    Args:
        sim: the simulation that owns the client.
        base_position: (3,) base of ``panda_link0`` in metres, world frame.
        yaw_rad: heading of the base about world z.
        control_dt_s: the period by which `advance` moves along the trajectory (seconds).
        name: body name in `sim`.
    """

    def __init__(
        self,
        sim: PyBulletSim,
        base_position: Vec,
        yaw_rad: float,
        control_dt_s: float,
        name: str = "robot",
    ) -> None:
        if control_dt_s <= 0:
            raise ValueError(f"control_dt_s must be > 0 seconds, got {control_dt_s}")
        self.sim = sim
        self.name = name
        self.control_dt_s = float(control_dt_s)
        self.uid = sim.load_urdf(
            name, "franka_panda/panda.urdf", base_position, yaw_quaternion(yaw_rad)
        )
        self.lower, self.upper = sim.joint_limits(self.uid, ARM_JOINTS)
        self._otg = Ruckig(N_ARM_JOINTS)
        self._inp = InputParameter(N_ARM_JOINTS)
        self._inp.max_velocity = PANDA_MAX_VELOCITY.tolist()
        self._inp.max_acceleration = PANDA_MAX_ACCELERATION.tolist()
        self._inp.max_jerk = PANDA_MAX_JERK.tolist()
        self._traj: Trajectory | None = None
        self._traj_t = 0.0
        self.q = PANDA_READY_Q.copy()
        self.qd = np.zeros(N_ARM_JOINTS)
        self.qdd = np.zeros(N_ARM_JOINTS)
        self.goal_q: np.ndarray | None = None
        #: incremented at every joint write: equal values mean the links have not moved
        self.pose_version = 0
        sim.set_joint_states(self.uid, list(FINGER_JOINTS), [FINGER_OPENING_M] * 2)
        self._write()

    # -- kinematics ------------------------------------------------------------------------------
    def _write(self) -> None:
        """Write `q` to the arm joints (velocities zero)."""
        self.sim.set_joint_states(self.uid, _ARM_JOINT_LIST, self.q.tolist())
        self.pose_version += 1

    def set_joints(self, q: Vec) -> None:
        """Put the arm at `q` (rad), at rest, with no trajectory."""
        self.q[:] = q
        self.qd[:] = 0.0
        self.qdd[:] = 0.0
        self._traj = None
        self.goal_q = None
        self._write()

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World (position (3,) m, quaternion (4,)) of the grasp target between the fingers."""
        return self.sim.link_pose(self.uid, EE_LINK)

    def solve_ik(
        self,
        pose: Vec,
        rest_q: Vec | None = None,
        iterations: int = 8,
        tolerance_m: float = 0.01,
    ) -> tuple[np.ndarray, float]:
        """Joint goal (7,) rad for the end-effector pose (x, y, z, qx, qy, qz, qw), and the
        remaining position error in metres.

        Damped-least-squares IK (`calculateInverseKinematics`) within the joint limits, with the
        ready pose as null-space rest pose, refined by re-solving from each result. If the full
        pose cannot be reached within `tolerance_m`, the orientation is dropped and the position
        alone is solved (the closer result is returned). The arm's state is restored afterwards.
        """
        goal = np.asarray(pose, dtype=np.float64)
        if goal.shape != (7,):
            raise ValueError(f"pose must be (x, y, z, qx, qy, qz, qw), got shape {goal.shape}")
        rest = PANDA_READY_Q if rest_q is None else np.asarray(rest_q, dtype=np.float64)
        saved = self.q.copy()
        q, err = self._ik_loop(goal, rest, iterations, use_orientation=True)
        if err > tolerance_m:
            q2, err2 = self._ik_loop(goal, rest, iterations, use_orientation=False)
            if err2 < err:
                q, err = q2, err2
        self.q[:] = saved
        self._write()
        return q, err

    def _ik_loop(
        self, pose: np.ndarray, rest: np.ndarray, iterations: int, use_orientation: bool
    ) -> tuple[np.ndarray, float]:
        lower, upper = self.lower.tolist(), self.upper.tolist()
        ranges = (self.upper - self.lower).tolist()
        q = rest.copy()
        best_q, best_err = q.copy(), np.inf
        for _ in range(iterations):
            self.q[:] = q
            self._write()
            kwargs = {
                "lowerLimits": [*lower, 0.0, 0.0],
                "upperLimits": [*upper, 0.04, 0.04],
                "jointRanges": [*ranges, 0.04, 0.04],
                "restPoses": [*rest.tolist(), 0.04, 0.04],
                "maxNumIterations": 200,
                "residualThreshold": 1e-6,
            }
            sol = self.sim.inverse_kinematics(
                self.uid, EE_LINK, pose[:3], pose[3:] if use_orientation else None, **kwargs
            )
            q = np.clip(sol[:N_ARM_JOINTS], self.lower, self.upper)
            self.q[:] = q
            self._write()
            err = float(np.linalg.norm(self.ee_pose()[0] - pose[:3]))
            if err < best_err:
                best_q, best_err = q.copy(), err
            if err < 1e-4:
                break
        return best_q, best_err

    # -- trajectories ----------------------------------------------------------------------------
    def plan_to(self, goal_q: Vec) -> float:
        """Plan a time-optimal jerk-limited trajectory from the current position, velocity and
        acceleration to rest at `goal_q` (rad). Returns its duration in seconds."""
        goal = np.clip(np.asarray(goal_q, dtype=np.float64), self.lower, self.upper)
        inp = self._inp
        inp.current_position = self.q.tolist()
        inp.current_velocity = self.qd.tolist()
        inp.current_acceleration = self.qdd.tolist()
        inp.target_position = goal.tolist()
        inp.target_velocity = [0.0] * N_ARM_JOINTS
        inp.target_acceleration = [0.0] * N_ARM_JOINTS
        traj = Trajectory(N_ARM_JOINTS)
        res = self._otg.calculate(inp, traj)
        if res not in (Result.Working, Result.Finished):
            raise RuntimeError(f"ruckig failed to plan ({res}) from q={self.q} to {goal}")
        self._traj = traj
        self._traj_t = 0.0
        self.goal_q = goal
        return float(traj.duration)

    @property
    def moving(self) -> bool:
        """True while a trajectory is being executed."""
        return self._traj is not None

    @property
    def time_to_go_s(self) -> float:
        """Seconds left on the current trajectory (0 when idle)."""
        return 0.0 if self._traj is None else max(0.0, self._traj.duration - self._traj_t)

    def advance(self, dt_s: float | None = None) -> bool:
        """Move along the trajectory by `dt_s` (default: the control period) and write the joints.

        Returns True if the arm moved.
        """
        traj = self._traj
        if traj is None:
            return False
        self._traj_t += self.control_dt_s if dt_s is None else dt_s
        if self._traj_t >= traj.duration:
            self.q[:] = self.goal_q
            self.qd[:] = 0.0
            self.qdd[:] = 0.0
            self._traj = None
        else:
            q, qd, qdd = traj.at_time(self._traj_t)
            self.q[:] = q
            self.qd[:] = qd
            self.qdd[:] = qdd
        self._write()
        return True
