"""The scene around the person and the robot: its static bodies, the robot's working poses and
the scene's behaviour (how the human reacts to the robot; `human_models.layouts.SceneRules`).

World frame, metres, radians; robot poses are (x, y, z, qx, qy, qz, qw).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from human_models.layouts import DOWN_QUAT, Layout, scene_rules
from reach_envs.human import HumanAgent
from reach_envs.robot import PANDA_READY_Q, PandaRobot
from reach_envs.sim import PyBulletSim
from reach_envs.task import closed_loop_stop, handover_point

_GREY, _WOOD, _LEG = (0.85, 0.85, 0.85, 1.0), (0.72, 0.55, 0.38, 1.0), (0.5, 0.4, 0.3, 1)
#: Target disc colours of scenes with up to 6 targets (MEDIRL's bowls: yellow, black, red,
#: green), cycled; larger grids use one translucent blue.
_TARGET_COLORS = ((0.9, 0.8, 0.1, 1), (0.1, 0.1, 0.1, 1), (0.85, 0.15, 0.15, 1), (0.1, 0.6, 0.2, 1))
_GRID_COLOR = (0.3, 0.3, 0.9, 0.6)


def build_scene(sim: PyBulletSim, layout: Layout) -> None:
    """Floor, table (with a visual leg) and one flat visual disc per target.

    The targets have no collision shape: they never take part in distance queries."""
    tz = layout.table_height_m
    sx, sy = layout.table_size_m
    c = layout.table_center
    sim.create_shape("floor", "box", (3.0, 3.0, 0.01), (0.5, 0.0, -0.01), rgba=_GREY)
    sim.create_shape("table", "box", (sx / 2, sy / 2, 0.02), (c[0], c[1], tz - 0.02), rgba=_WOOD)
    sim.create_shape(
        "table_leg",
        "box",
        (0.05, 0.05, (tz - 0.04) / 2),
        (c[0], c[1], (tz - 0.04) / 2),
        rgba=_LEG,
        ghost=True,
    )
    grid = layout.n_targets > 6
    for i, (pos, r) in enumerate(zip(layout.targets, layout.target_radius_m, strict=True)):
        rgba = _GRID_COLOR if grid else _TARGET_COLORS[i % 4]
        sim.create_shape(
            f"target/{i}",
            "cylinder",
            (float(r) * (0.9 if grid else 1.0), 0.004),
            (pos[0], pos[1], tz + 0.002),
            rgba=rgba,
            ghost=True,
        )


@dataclass(frozen=True)
class RobotGoals:
    """The robot's joint goals (rad): `ready_q` (7,) at rest, `goal_q` (K, 7) per target, and
    the largest IK position error (m) over the goals."""

    ready_q: np.ndarray
    goal_q: np.ndarray
    ik_error_m: float


def solve_goals(robot: PandaRobot, layout: Layout) -> RobotGoals:
    """Joint goals of the layout's robot goals (at the scene's work height if it has one) and
    of the ready pose above their centroid, toward the robot base (`SceneRules`)."""
    rules = scene_rules(layout)
    goals = np.array(layout.robot_goals, dtype=np.float64)
    if rules.work_height_m is not None:
        goals[:, 2] = layout.table_height_m + rules.work_height_m
    centroid = layout.robot_goals[:, :3].mean(axis=0)
    toward = layout.robot_base[:2] - centroid[:2]
    toward /= max(float(np.linalg.norm(toward)), 1e-9)
    back = rules.ready_back_m
    orn = layout.robot_goals[0, 3:] if rules.ready_goal_orientation else np.array(DOWN_QUAT)
    ready_pos = [
        centroid[0] + back * toward[0],
        centroid[1] + back * toward[1],
        float(layout.robot_goals[:, 2].max()) + rules.ready_up_m,
    ]
    ready_q, _ = robot.solve_ik(np.array([*ready_pos, *orn]), rest_q=PANDA_READY_Q)
    uniq, inverse = np.unique(goals, axis=0, return_inverse=True)
    sols, errs = [], []
    for g in uniq:
        q, e = robot.solve_ik(g, rest_q=ready_q)
        sols.append(q)
        errs.append(e)
    goal_q = np.array(sols)[np.asarray(inverse).reshape(-1)]
    return RobotGoals(ready_q, goal_q, float(max(errs)))


class OpenLoop:
    """The scene behaviour where the person reaches all the way whatever the robot does, and no
    contact is intended (the base of every scene behaviour)."""

    def react(self, commitment: int, target: int, k: int, dt_s: float) -> None:
        """After the robot's move at step `k`: change the human's motion if the scene says so
        (`commitment`: the robot's target, -1 = none; `target`: the human's; `dt_s`: the step)."""

    def intended_contact(self, commitment: int, target: int) -> bool:
        """Whether the reaching arm is meant to meet the robot (not a conflict)."""
        return False


class HandoverLoop(OpenLoop):
    """The closed handover loop (MEDIRL): once the robot heads for (or waits at) the *correct*
    handover point ``layout.robot_goals[target, :3]`` before the hand has passed it, the hand
    re-targets to that point, arriving no earlier than the gripper, and the env takes no further
    commit (the rule: `reach_envs.task.closed_loop_stop`). While the commitment is correct the
    reaching arm's contact with the robot is intended."""

    def __init__(self, layout: Layout, human: HumanAgent, robot: PandaRobot) -> None:
        self.layout, self.human, self.robot = layout, human, robot

    def react(self, commitment: int, target: int, k: int, dt_s: float) -> None:
        human, lay = self.human, self.layout
        if human.retargeted or not closed_loop_stop(lay, human.hand, k - 1, commitment, target):
            return  # no correct commitment yet, too late, or the hand passed the handover point
        width_m = 2.0 * float(lay.target_radius_m[0])
        meet = handover_point(lay, target)
        human.retarget(k, meet, dt_s, self.robot.time_to_go_s + dt_s, width_m)

    def intended_contact(self, commitment: int, target: int) -> bool:
        return commitment == target


def scene_behaviour(layout: Layout, human: HumanAgent, robot: PandaRobot) -> OpenLoop:
    """The behaviour of `layout`'s scene (`SceneRules.closed_loop_handover`)."""
    if scene_rules(layout).closed_loop_handover:
        return HandoverLoop(layout, human, robot)
    return OpenLoop()
