"""Robot and simulation pieces: ruckig limits, re-commit continuity, IK, sim lifecycle."""

from __future__ import annotations

import numpy as np
import pytest

from human_models.layouts import LAYOUTS
from reach_envs.robot import (
    PANDA_MAX_ACCELERATION,
    PANDA_MAX_JERK,
    PANDA_MAX_VELOCITY,
    PANDA_READY_Q,
    PandaRobot,
)
from reach_envs.sim import PyBulletSim

DT = 1.0 / 240.0


@pytest.fixture
def robot():
    sim = PyBulletSim()
    lay = LAYOUTS["handover"]
    rob = PandaRobot(sim, lay.robot_base, lay.robot_yaw_rad, DT)
    yield rob
    sim.close()


def _run(rob: PandaRobot, n: int) -> np.ndarray:
    out = []
    for _ in range(n):
        rob.advance()
        out.append(np.concatenate([rob.q, rob.qd, rob.qdd]))
    return np.array(out)


def test_ruckig_respects_panda_limits_and_reaches_goal(robot):
    goal = PANDA_READY_Q + np.array([0.8, -0.5, 0.6, 0.7, -0.9, 0.5, 1.0])
    duration = robot.plan_to(goal)
    states = _run(robot, int(np.ceil(duration / DT)) + 2)
    q, qd, qdd = states[:, :7], states[:, 7:14], states[:, 14:]
    assert np.all(np.abs(qd) <= PANDA_MAX_VELOCITY + 1e-6)
    assert np.all(np.abs(qdd) <= PANDA_MAX_ACCELERATION + 1e-6)
    # jerk from finite differences of the sampled acceleration stays within the limit
    jerk = np.diff(qdd, axis=0) / DT
    assert np.all(np.abs(jerk) <= PANDA_MAX_JERK * 1.01 + 1e-6)
    np.testing.assert_allclose(q[-1], goal, atol=1e-9)
    assert not robot.moving
    # time-optimal: at least one joint saturates one of its limits on this long move
    assert np.any(np.abs(qd).max(axis=0) > 0.99 * PANDA_MAX_VELOCITY)


def test_recommit_is_continuous_in_velocity_and_acceleration(robot):
    robot.plan_to(PANDA_READY_Q + 0.8)
    before = _run(robot, 60)
    q0, qd0, qdd0 = robot.q.copy(), robot.qd.copy(), robot.qdd.copy()
    assert np.linalg.norm(qd0) > 0.5  # mid-motion
    robot.plan_to(PANDA_READY_Q - 0.6)
    after = _run(robot, 1)
    # one control period later the velocity changed by at most a_max·dt (no jump)
    assert np.all(np.abs(after[0, 7:14] - qd0) <= PANDA_MAX_ACCELERATION * DT + 1e-9)
    assert np.all(np.abs(after[0, 14:] - qdd0) <= PANDA_MAX_JERK * DT + 1e-9)
    assert np.all(np.abs(after[0, :7] - q0) <= PANDA_MAX_VELOCITY * DT + 1e-9)
    assert before.shape == (60, 21)


def test_ik_reaches_every_layout_goal():
    for lay in LAYOUTS.values():
        sim = PyBulletSim()
        rob = PandaRobot(sim, lay.robot_base, lay.robot_yaw_rad, DT)
        for g in np.unique(lay.robot_goals, axis=0):
            q, err = rob.solve_ik(g)
            rob.set_joints(q)
            assert np.linalg.norm(rob.ee_pose()[0] - g[:3]) == pytest.approx(err, abs=1e-6)
            assert err < 0.01, f"{lay.name}: goal {g[:3]} missed by {err:.3f} m"
            assert np.all(q >= rob.lower - 1e-9) and np.all(q <= rob.upper + 1e-9)
        sim.close()


def test_sim_close_is_idempotent_and_clients_independent():
    a, b = PyBulletSim(), PyBulletSim()
    assert a.client_id != b.client_id
    a.create_shape("box", "box", (0.1, 0.1, 0.1), (0.0, 0.0, 0.5))
    b.create_shape("ball", "sphere", (0.05,), (0.0, 0.0, 0.1))
    assert a.body_names == ("box",) and b.body_names == ("ball",)
    d = a.min_distance(a.body("box"), a.body("box"), 0.2)
    assert d <= 0.0
    with pytest.raises(ValueError, match="box"):
        a.body("nothing")
    a.close()
    a.close()
    assert a.closed and not b.closed
    b.close()


def test_distance_query_matches_geometry():
    sim = PyBulletSim()
    sim.create_shape("s1", "sphere", (0.05,), (0.0, 0.0, 1.0))
    sim.create_shape("c1", "capsule", (0.04, 0.3), (0.3, 0.0, 1.0))  # axis along z
    d = sim.min_distance(sim.body("s1"), sim.body("c1"), 1.0)
    assert d == pytest.approx(0.3 - 0.05 - 0.04, abs=1e-4)
    assert sim.min_distance(sim.body("s1"), sim.body("c1"), 0.1) == 0.1  # capped
    sim.close()
