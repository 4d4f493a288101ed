"""The env's per-step shortcuts change no result: the batched robot joint write and the skipped
human pose writes."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pybullet as p

import reach_envs  # noqa: F401  (registers the ids)
from human_models.data import JOINT_NAMES
from reach_envs.robot import ARM_JOINTS

WRIST_R, TIP_R = JOINT_NAMES.index("wrist_r"), JOINT_NAMES.index("fingertip_r")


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


def test_human_capsules_follow_the_skeleton_and_a_new_motion_is_written():
    env = gym.make("ReachEnvs/Handover-v0")
    u = env.unwrapped
    env.reset(seed=4)
    cid = u.sim.client_id
    human = u.human
    for _ in range(5):
        env.step(0)
    caps = human.capsules
    assert caps.shown_frame == u.frame
    # the right hand's capsule spans wrist -> fingertip of the true skeleton at this frame
    j = human.joints[u.frame]
    pos, _ = p.getBasePositionAndOrientation(caps.arm_uids[-1], physicsClientId=cid)
    np.testing.assert_allclose(pos, 0.5 * (j[WRIST_R] + j[TIP_R]), atol=1e-9)
    # a new motion invalidates the shown frame: show() must write again
    caps.set_motion(human.joints + 0.05, human.pelvis, human.body.hand_side, start=0)
    assert caps.shown_frame == -1
    caps.show(u.frame)
    pos, _ = p.getBasePositionAndOrientation(caps.arm_uids[-1], physicsClientId=cid)
    np.testing.assert_allclose(pos, 0.5 * (j[WRIST_R] + j[TIP_R]) + 0.05, atol=1e-9)
    env.close()


def test_partial_pose_writes_leave_no_stale_body():
    """`show` writes only the bodies that moved since the shown frame; the scene must be the
    same as after writing every body (a handover re-target and the final hold included)."""
    env = gym.make("ReachEnvs/Handover-v0")
    u = env.unwrapped
    cid = u.sim.client_id
    human = u.human.capsules

    def poses():
        return [p.getBasePositionAndOrientation(b, physicsClientId=cid) for b in human.body_uids]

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
