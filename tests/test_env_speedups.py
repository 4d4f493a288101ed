"""The env's per-step shortcuts change no result: the separation prefilter, the batched robot
joint write, the skipped human pose writes and the bounding geometry they rely on."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pybullet as p
import pytest

import reach_envs  # noqa: F401  (registers the ids)
from reach_envs.robot import ARM_JOINTS
from reach_envs.sim import PyBulletSim, sphere_thresholds, spheres_near


def _episodes(env_id: str, seeds: range, rng: np.random.Generator):
    """Yield after every step of random-commit episodes (wrong and re-commits included)."""
    env = gym.make(env_id)
    try:
        for seed in seeds:
            env.reset(seed=seed)
            while True:
                a = int(rng.integers(1, env.action_space.n)) if rng.random() < 0.15 else 0
                _, _, te, tr, _ = env.step(a)
                yield env.unwrapped
                if te or tr:
                    break
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ["ReachEnvs/Handover-v0", "ReachEnvs/SortBins-v0"])
def test_prefiltered_separation_equals_unfiltered(env_id, monkeypatch):
    calls = {"n": 0}
    real = PyBulletSim.min_distance

    def counting(self, *args, **kwargs):
        calls["n"] += 1
        return real(self, *args, **kwargs)

    monkeypatch.setattr(PyBulletSim, "min_distance", counting)
    near = skipped = steps = 0
    for u in _episodes(env_id, range(6), np.random.default_rng(3)):
        calls["n"] = 0
        filtered = u._measure_separation(prefilter=True)
        n_filtered = calls["n"]
        calls["n"] = 0
        exact = u._measure_separation(prefilter=False)
        assert filtered == exact  # bit-identical, not approximately
        assert u._last_separation_m == exact  # what the step fed to the task
        near += exact < u._query_m
        skipped += n_filtered < calls["n"]
        steps += 1
    # both regimes were exercised: arm within the query range, and queries skipped
    assert near > 0
    assert skipped > steps // 4


def test_sphere_prefilter_never_misses_a_close_capsule():
    """Whenever PyBullet measures a capsule within the gap of the robot, the bounding spheres of
    the robot links and of the capsule's two halves flag it (random arm poses and capsules)."""
    env = gym.make("ReachEnvs/Grid2x2-v0")
    u = env.unwrapped
    robot, cid = u.robot, u.sim.client_id
    rng = np.random.default_rng(0)
    length, radius, gap = 0.25, 0.04, 0.3
    col = p.createCollisionShape(p.GEOM_CAPSULE, radius=radius, height=length, physicsClientId=cid)
    cap = p.createMultiBody(0.0, col, -1, [0, 0, 0], physicsClientId=cid)
    base = np.asarray(u.layout.robot_base)
    cap_radii = np.full(2, length / 4 + radius)
    close = flagged_far = 0
    for _ in range(200):
        robot.set_joints(rng.uniform(robot.lower, robot.upper))
        pos = base + rng.uniform([-1.0, -1.0, 0.0], [1.0, 1.0, 1.3])
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        quat = np.append(np.cross([0.0, 0.0, 1.0], axis), 1.0 + axis[2])
        quat /= np.linalg.norm(quat)
        p.resetBasePositionAndOrientation(cap, pos, quat, physicsClientId=cid)
        pts = p.getClosestPoints(robot.uid, cap, gap, physicsClientId=cid)
        true_close = any(pt[8] < gap for pt in pts)
        halves = np.array([pos - length / 4 * axis, pos + length / 4 * axis])
        centers, radii = robot.bounding_spheres()
        near = spheres_near(centers, halves, sphere_thresholds(radii, cap_radii, gap))
        if true_close:
            close += 1
            assert any(near)
        else:
            flagged_far += any(near)
    assert close > 20  # the close case was exercised
    assert flagged_far < 200 - close  # and the filter rejects some far capsules


def test_batched_joint_write_matches_per_joint_resets():
    env = gym.make("ReachEnvs/Handover-v0")
    u = env.unwrapped
    robot, cid = u.robot, u.sim.client_id
    links = list(range(p.getNumJoints(robot.uid, physicsClientId=cid)))
    q = np.random.default_rng(1).uniform(robot.lower, robot.upper)
    version = robot.pose_version
    robot.set_joints(q)
    assert robot.pose_version > version
    batched = p.getLinkStates(robot.uid, links, computeForwardKinematics=1, physicsClientId=cid)
    robot.set_joints(robot.lower)
    for j in ARM_JOINTS:
        p.resetJointState(robot.uid, j, q[j], physicsClientId=cid)
    single = p.getLinkStates(robot.uid, links, computeForwardKinematics=1, physicsClientId=cid)
    assert batched == single
    env.close()


def test_human_capsules_match_pybullet_and_skip_is_safe():
    env = gym.make("ReachEnvs/Handover-v0")
    u = env.unwrapped
    env.reset(seed=4)
    cid = u.sim.client_id
    human = u.human
    for _ in range(5):
        env.step(0)
    assert human.shown_frame == u._k
    ends, radii = human.arm_capsules()
    for uid, (a, b), r in zip(human.arm_uids, ends, radii, strict=True):
        pos, orn = p.getBasePositionAndOrientation(uid, physicsClientId=cid)
        axis = np.array(p.getMatrixFromQuaternion(orn)).reshape(3, 3)[:, 2]
        half = p.getCollisionShapeData(uid, -1, physicsClientId=cid)[0][3][0] / 2
        np.testing.assert_allclose(a, np.array(pos) - half * axis, atol=1e-9)
        np.testing.assert_allclose(b, np.array(pos) + half * axis, atol=1e-9)
        assert r == pytest.approx(p.getCollisionShapeData(uid, -1, physicsClientId=cid)[0][3][1])
    # a new motion invalidates the shown frame: show() must write again
    human.set_motion(u._true_joints + 0.05, u._pelvis, u._body.hand_side, start=0)
    assert human.shown_frame == -1
    human.show(u._k)
    pos, _ = p.getBasePositionAndOrientation(human.arm_uids[0], physicsClientId=cid)
    ends, _ = human.arm_capsules()
    np.testing.assert_allclose(pos, ends[0].mean(axis=0), atol=1e-9)
    env.close()


def test_partial_pose_writes_leave_no_stale_body():
    """`show` writes only the bodies that moved since the shown frame; the scene must be the
    same as after writing every body (a handover re-target and the final hold included)."""
    env = gym.make("ReachEnvs/Handover-v0")
    u = env.unwrapped
    cid = u.sim.client_id
    human = u.human
    uids = [*human._uids, human._head_uid]

    def poses():
        return [p.getBasePositionAndOrientation(b, physicsClientId=cid) for b in uids]

    skipped = 0
    for seed in range(3):
        env.reset(seed=seed)
        done, k = False, 0
        while not done:
            _, _, te, tr, _ = env.step(u.oracle_action() if k == 2 else 0)
            done, k = te or tr, k + 1
            frame = human.shown_frame
            skipped += frame >= 1 and not all(human._changed[frame])
            partial = poses()
            human._shown = -1  # force a full write of the same frame
            human.show(frame)
            assert poses() == partial
    assert skipped > 0  # some writes were actually skipped
    env.close()
