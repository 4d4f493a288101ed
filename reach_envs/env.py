"""`ReachEnv`: the Gymnasium environment of every scene (one class, configured by the layout)."""

from __future__ import annotations

import math
import os
from typing import Any, ClassVar, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from human_models.body import BodyModel, skeleton_from_hand
from human_models.data import N_JOINTS, ReachDataset, ReachTrajectory
from human_models.ergonomics import physical_workload
from human_models.layouts import DOWN_QUAT, LAYOUT_NAMES, Layout, get_layout
from human_models.prior import TaskPrior, procedure_sample
from human_models.sensors import SENSOR_NAMES, apply_sensor, get_sensor, resample
from human_models.synthesis import (
    SubjectProfile,
    fitts_duration_s,
    make_subjects,
    minimum_jerk_retarget,
    sample_reach,
)
from reach_envs.human import CapsuleHuman, pelvis_point
from reach_envs.robot import PANDA_MAX_VELOCITY, PANDA_READY_Q, PandaRobot
from reach_envs.sim import PyBulletSim, sphere_thresholds, spheres_near
from reach_envs.task import DEFAULT_SAFETY_MARGIN_M, ReachTask

RenderMode = Literal["human", "rgb_array"]
RENDER_MODES: tuple[str, ...] = ("human", "rgb_array")
SPLITS: tuple[str | None, ...] = (None, "train", "test")

#: Robot working height above the table for layouts whose work places are far enough from every
#: target (>= 0.5 m) to work *in* the place instead of hovering at the layout's approach pose. In
#: `sort_bins` the robot then works inside a bin, so a wrong commit that sends it into the human's
#: bin is a measured conflict.
WORK_HEIGHT_M: dict[str, float] = {"sort_bins": 0.10}
#: Probability that a synthesized sequence follows the procedure (as `synthesize`'s default).
P_FOLLOW = 0.8
#: Extra slack (m) on the separation prefilter's sphere test, for collision margins and round-off,
#: so that it never skips a query that could return a distance below the query range.
_SLACK_M = 0.01
#: Use the separation prefilter in `step`. Off: on one core (best-of CPU time) it changed the
#: step rate by -5 % (SortBins), -4 % (Handover), -3 % (Grid3x3, Assembly), +7 % (Grid2x2) and
#: +21 % (HintGrid): `getClosestPoints` with a distance threshold already rejects a far pair in
#: ~3 µs, about what the sphere test and the link-state read cost. Exact either way
#: (tests/test_env_speedups.py).
_SEPARATION_PREFILTER = False


def _fill_nan(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Linear interpolation over NaN rows of (T, ...) `x` (ends held)."""
    x = np.array(x, dtype=np.float64)
    flat = x.reshape(len(t), -1)
    ok = np.all(np.isfinite(flat), axis=1)
    if ok.all():
        return x
    if not ok.any():
        raise ValueError("a reach has no finite frame; cannot replay it")
    for c in range(flat.shape[1]):
        flat[~ok, c] = np.interp(t[~ok], t[ok], flat[ok, c])
    return flat.reshape(x.shape)


class ReachEnv(gym.Env):
    """Early intent prediction of a human reach beside a Franka Panda.

    ## Description
    A person (a capsule body driven by a synthesized or recorded 13-joint skeleton) reaches for
    one of K targets of a scene (`human_models.layouts`). The agent watches the sensor stream and
    decides, as early as it safely can, which target the reach is for; a commit sends the robot
    (PyBullet Franka Panda, kinematic, ruckig jerk-limited joint trajectories within the Panda's
    datasheet limits) to that target's robot goal ``layout.robot_goals[k]``: a complementary,
    conflict-free work place (``bins``/``assembly`` scenes; in ``sort_bins`` the robot works
    inside that bin, `WORK_HEIGHT_M`) or the handover point (``handover``). A wrong commit can
    send the robot where the hand goes: conflicts are measured with PyBullet distance queries
    between the robot's links and the human's arms and hands.

    In ``handover`` the loop is closed: once the robot heads for (or waits at) the *correct*
    handover point before the hand has passed it, the hand re-targets (minimum jerk from its
    current state) to that point, arriving no earlier than the gripper, so an early correct
    commit shortens the reach and lowers the physical workload; a wrong or late handover point
    leaves the person reaching all the way. While the hand meets the gripper the reaching arm's
    separation is not counted as a conflict (intended contact).

    One env step is one sensor frame (``1 / rate`` of the `sensor` preset). Physics uses the true
    pose; noise, rate and dropouts apply to the observation only.

    ## Action Space
    ``Discrete(K + 1)``: 0 = wait; ``k >= 1`` = commit to target ``k - 1``. Committing to the
    current commitment is a no-op; a different target re-commits (the robot replans from its
    current position, velocity and acceleration) at a cost. Actions after the deadline (the
    reach's last frame) or once a handover has started are ignored.

    ## Observation Space
    ``Dict`` (float32; world frame, metres, radians; ``flatten=True`` gives the same values
    concatenated in this key order as a ``Box``):
      - ``commitment`` (K+1,): one-hot of the current commitment (index 0 = none).
      - ``elapsed`` (1,): time since the reach started / the time limit, in [0, 1].
      - ``hand`` (W, 3): the last W observed hand positions, oldest first. Dropouts (NaN frames)
        are filled with the last valid observation (before any: the layout's nominal start).
      - ``hand_valid`` (W,): 1 where the row is a real observation, 0 where it was filled.
      - ``joints`` (13, 3): the latest observed skeleton (dropouts filled the same way); only
        when the human source has a skeleton.
      - ``robot_q`` (7,), ``robot_qd`` (7,): Panda joint positions (rad) and velocities (rad/s).
    ``info["sensor_frames"]`` carries the raw frames received since the previous call: ``t``
    (n,) s since the reach start, ``hand`` (n, 3) (NaN on dropouts) and ``joints`` (n, 13, 3).

    ## Rewards
    Weights (argument ``reward_weights``, defaults in `reach_envs.task.DEFAULT_REWARD_WEIGHTS`):
      - ``correct`` (1.0): +w for a correct final commitment, -w for a wrong one or none by the
        deadline; given at the episode's end.
      - ``early`` (0.5): if correct, w·(1 - decision_fraction), with the decision fraction = time
        of the commit to the final target / reach duration; at the end.
      - ``conflict`` (1.0): -w once, when the separation first falls below ``safety_margin_m``.
      - ``recommit`` (0.1): -w per change of commitment.
      - ``ergo`` (0.2): -w·TI/100 at the end, TI = 0.569·PWL + MWL (MEDIRL Eq. 12;
        `human_models.ergonomics`), PWL from the executed reach, MWL from wrong commits,
        re-commits, waiting and near misses.
    Each term is in ``info["reward_terms"]`` and as ``info["r_<term>"]``. ``info`` also has
    ``true_target``, ``commitment`` (-1 = none), ``decision_time_s`` and ``decision_fraction``
    (-1.0 before any commit), ``correct``, ``conflict``, ``min_separation_m`` (so far, capped at
    the distance-query range), ``pwl``, ``mwl``, ``ti`` (-1.0 until the episode's last step),
    ``hand_path_m`` (the true hand's path so far).

    ## Starting State
    The robot rests at a ready pose above the scene's robot goals; the person is at the first
    frame of a new reach (target, start, subject drawn from the env's RNG; in sequence scenes a
    step of a task sequence, with the task prior of its history in ``info["task_prior"]``).

    ## Episode End
    Terminated when the reach is over (its last frame, or the hand met the gripper) and the robot
    has stopped. Truncated when the time since the reach start exceeds the reach duration plus
    ``max_hold_s``.

    ## Arguments
    - ``layout``: scene layout name (`human_models.layouts.LAYOUT_NAMES`) or a `Layout`.
    - ``sensor``: sensor preset (`human_models.sensors.SENSOR_NAMES`); default the layout's.
    - ``human_source``: ``"synth"`` (default), a `ReachDataset` or a path to a saved one.
    - ``split``: with a dataset, ``None`` (all), ``"train"`` or ``"test"`` of
      ``dataset.split("random", seed=split_seed)``.
    - ``reward_weights``: mapping term -> weight (names in `reach_envs.task.REWARD_TERMS`).
    - ``safety_margin_m``: conflict threshold (default 0.10 m; ISO/TS 15066 SSM idea).
    - ``window``: W, hand frames in the observation (default 10).
    - ``flatten``: return a flat ``Box`` observation.
    - ``max_hold_s``: time allowed after the reach for the robot to finish (default 3.0 s).
    - ``n_subjects``: synthetic subject pool size (default 8).
    - ``render_mode``: ``None``, ``"rgb_array"`` or ``"human"`` (PyBullet GUI).

    ## Version History
    - v0: initial release.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": list(RENDER_MODES), "render_fps": 30}

    def __init__(
        self,
        layout: str | Layout = "handover",
        *,
        sensor: str | None = None,
        human_source: str | os.PathLike[str] | ReachDataset = "synth",
        split: Literal["train", "test"] | None = None,
        split_seed: int = 0,
        reward_weights: dict[str, float] | None = None,
        safety_margin_m: float = DEFAULT_SAFETY_MARGIN_M,
        window: int = 10,
        flatten: bool = False,
        max_hold_s: float = 3.0,
        n_subjects: int = 8,
        render_mode: RenderMode | None = None,
        render_size: tuple[int, int] = (480, 360),
    ) -> None:
        if not isinstance(layout, Layout) and layout not in LAYOUT_NAMES:
            raise ValueError(f"unknown scene layout {layout!r}; expected one of {LAYOUT_NAMES}")
        self.layout: Layout = get_layout(layout)
        if render_mode not in (None, *RENDER_MODES):
            raise ValueError(
                f"unknown render_mode {render_mode!r}; expected None or one of {RENDER_MODES}"
            )
        if sensor is not None and not isinstance(sensor, str):
            raise ValueError(f"sensor must be a preset name in {SENSOR_NAMES}, got {sensor!r}")
        self.sensor = get_sensor(sensor or self.layout.default_sensor)
        if split not in SPLITS:
            raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
        if window < 1:
            raise ValueError(f"window must be >= 1 frame, got {window}")
        if max_hold_s <= 0:
            raise ValueError(f"max_hold_s must be > 0 seconds, got {max_hold_s}")
        self.task = ReachTask(reward_weights, safety_margin_m)
        self.dataset = self._load_source(human_source, split, split_seed)
        self._explicit_sensor = sensor is not None
        self.rate_hz = float(self.sensor.rate_hz or self._source_rate())
        self.dt_s = 1.0 / self.rate_hz
        self.window = int(window)
        self.flatten = bool(flatten)
        self.max_hold_s = float(max_hold_s)
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))
        self.metadata = {**self.metadata, "render_fps": round(self.rate_hz)}
        self._subjects: list[SubjectProfile] = make_subjects(
            n_subjects, np.random.default_rng(12345), hand_side=self.layout.hand_side
        )
        self._prior = (
            TaskPrior.from_procedure(
                self.layout.procedure, self.layout.n_targets, p_follow=P_FOLLOW
            )
            if self.layout.sequences
            else None
        )
        self.has_skeleton = self.dataset is None or all(
            tr.joints is not None for tr in self.dataset
        )
        k = self.layout.n_targets
        self.action_space = spaces.Discrete(k + 1)
        self._n_actions = k + 1

        # --- physics ---
        self.sim = PyBulletSim(gui=render_mode == "human")
        self._build_scene()
        self.robot = PandaRobot(
            self.sim, self.layout.robot_base, self.layout.robot_yaw_rad, self.dt_s
        )
        self.human = CapsuleHuman(self.sim)
        self._ready_q, self._goal_q, self.ik_error_m = self._solve_goals()
        self.robot.set_joints(self._ready_q)
        self._query_m = max(0.3, 2.0 * self.task.safety_margin_m)
        self._near_radii: np.ndarray | None = None  # separation prefilter cache
        self._near_thr = np.zeros((0, 0))
        self._robot_obs_version = -1  # observation cache of the robot's joint state
        self._seg_src: np.ndarray | None = None  # hand path segment lengths (`_path_length`)
        self._seg, self._seg_n = np.zeros(0), 0

        # --- observation space ---
        big = np.float32(10.0)
        obs = {
            "commitment": spaces.Box(0.0, 1.0, (k + 1,), np.float32),
            "elapsed": spaces.Box(0.0, 1.0, (1,), np.float32),
            "hand": spaces.Box(-big, big, (self.window, 3), np.float32),
            "hand_valid": spaces.Box(0.0, 1.0, (self.window,), np.float32),
        }
        if self.has_skeleton:
            obs["joints"] = spaces.Box(-big, big, (N_JOINTS, 3), np.float32)
        obs["robot_q"] = spaces.Box(
            self.robot.lower.astype(np.float32), self.robot.upper.astype(np.float32)
        )
        vmax = PANDA_MAX_VELOCITY.astype(np.float32)
        obs["robot_qd"] = spaces.Box(-vmax, vmax)
        self.dict_observation_space = spaces.Dict(obs)
        self._obs_keys = tuple(self.dict_observation_space.spaces)
        if self.flatten:
            self.observation_space = spaces.flatten_space(self.dict_observation_space)
        else:
            self.observation_space = self.dict_observation_space
        self._k = 0
        self._ready = False

    # -- construction helpers --------------------------------------------------------------------
    def _load_source(self, source: Any, split: str | None, split_seed: int) -> ReachDataset | None:
        if isinstance(source, str) and source == "synth":
            if split is not None:
                raise ValueError("split applies to a dataset human_source, not 'synth'")
            return None
        if isinstance(source, str | os.PathLike):
            if not os.path.exists(source):
                raise ValueError(
                    f"human_source {str(source)!r} is neither 'synth' nor an existing dataset file"
                )
            source = ReachDataset.load(source)
        if not isinstance(source, ReachDataset):
            raise ValueError(
                f"human_source must be 'synth', a ReachDataset or a path, got {type(source)}"
            )
        if source.layout.name != self.layout.name:
            raise ValueError(
                f"dataset layout {source.layout.name!r} does not match the scene's layout "
                f"{self.layout.name!r}; use the env of {source.layout.name!r} "
                f"(one of {LAYOUT_NAMES})"
            )
        if split is not None:
            train, test = source.split("random", seed=split_seed)
            source = train if split == "train" else test
        if len(source) == 0:
            raise ValueError("the dataset (split) has no reaches")
        return source

    def _source_rate(self) -> float:
        if self.dataset is None:
            return float(self.layout.rate_hz)
        return float(self.dataset[0].rate_hz)

    def _build_scene(self) -> None:
        lay, sim = self.layout, self.sim
        tz = lay.table_height_m
        sx, sy = lay.table_size_m
        c = lay.table_center
        grey, wood = (0.85, 0.85, 0.85, 1.0), (0.72, 0.55, 0.38, 1.0)
        sim.create_shape("floor", "box", (3.0, 3.0, 0.01), (0.5, 0.0, -0.01), rgba=grey)
        sim.create_shape("table", "box", (sx / 2, sy / 2, 0.02), (c[0], c[1], tz - 0.02), rgba=wood)
        sim.create_shape(
            "table_leg", "box", (0.05, 0.05, (tz - 0.04) / 2), (c[0], c[1], (tz - 0.04) / 2),
            rgba=(0.5, 0.4, 0.3, 1), ghost=True,
        )  # fmt: skip
        # targets: flat visual discs (no collision: they never take part in distance queries)
        colors = [(0.9, 0.8, 0.1, 1), (0.1, 0.1, 0.1, 1), (0.85, 0.15, 0.15, 1), (0.1, 0.6, 0.2, 1)]
        for i, (pos, r) in enumerate(zip(lay.targets, lay.target_radius_m, strict=True)):
            rgba = colors[i % 4] if lay.n_targets <= 6 else (0.3, 0.3, 0.9, 0.6)
            sim.create_shape(
                f"target/{i}", "cylinder", (float(r) * (0.9 if lay.n_targets > 6 else 1.0), 0.004),
                (pos[0], pos[1], tz + 0.002), rgba=rgba, ghost=True,
            )  # fmt: skip

    def _solve_goals(self) -> tuple[np.ndarray, np.ndarray, float]:
        lay = self.layout
        goals = np.array(lay.robot_goals, dtype=np.float64)
        if lay.name in WORK_HEIGHT_M:
            goals[:, 2] = lay.table_height_m + WORK_HEIGHT_M[lay.name]
        # ready pose: above the goals' centroid, toward the robot base (handover: behind and above
        # the handover points, with their orientation, clear of the lifted hand paths)
        centroid = lay.robot_goals[:, :3].mean(axis=0)
        toward = lay.robot_base[:2] - centroid[:2]
        toward /= max(float(np.linalg.norm(toward)), 1e-9)
        back, up = (0.22, 0.20) if lay.kind == "handover" else (0.25, 0.10)
        orn = lay.robot_goals[0, 3:] if lay.kind == "handover" else np.array(DOWN_QUAT)
        ready_pos = [
            centroid[0] + back * toward[0],
            centroid[1] + back * toward[1],
            float(lay.robot_goals[:, 2].max()) + up,
        ]
        ready_q, _ = self.robot.solve_ik(np.array([*ready_pos, *orn]), rest_q=PANDA_READY_Q)
        uniq, inverse = np.unique(goals, axis=0, return_inverse=True)
        sols, errs = [], []
        for g in uniq:
            q, e = self.robot.solve_ik(g, rest_q=ready_q)
            sols.append(q)
            errs.append(e)
        goal_q = np.array(sols)[np.asarray(inverse).reshape(-1)]
        return ready_q, goal_q, float(max(errs))

    # -- episode source --------------------------------------------------------------------------
    def _sample_reach(self) -> tuple[ReachTrajectory, ReachTrajectory, np.ndarray | None]:
        """(truth, observation, task prior) for a new episode."""
        rng, lay = self.np_random, self.layout
        prior = None
        if self.dataset is not None:
            rec = self.dataset[int(rng.integers(len(self.dataset)))]
            truth = rec.replace(
                hand=_fill_nan(rec.t, rec.hand),
                joints=None if rec.joints is None else _fill_nan(rec.t, rec.joints),
                arm_angles=None,
            )
            if self._explicit_sensor:
                obs = apply_sensor(truth, self.sensor, rng)
                truth = resample(truth, self.rate_hz) if self.sensor.rate_hz else truth
            else:
                obs = rec
            return truth, obs, prior
        subject = self._subjects[int(rng.integers(len(self._subjects)))]
        start_pos = None
        if lay.sequences:
            seq = procedure_sample(lay, rng, P_FOLLOW)
            step = int(rng.integers(len(seq)))
            target = seq[step]
            prior = self._prior.probs(seq[:step])
            if lay.kind == "assembly" and step > 0:  # continuous task: start at the last place
                start_pos = lay.targets[seq[step - 1]] + np.array([0.0, 0.0, 0.02])
        else:
            target = int(rng.integers(lay.n_targets))
        truth = sample_reach(
            lay, rng, target=target, subject=subject, rate_hz=self.rate_hz, start_pos=start_pos
        )
        obs = apply_sensor(truth, self.sensor, rng)
        return truth, obs, prior

    # -- gym API ---------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        truth, obs, prior = self._sample_reach()
        if options and "trajectory" in options:  # replay a given reach (tests, tools)
            truth = options["trajectory"]
            obs = options.get("observed", truth)
            prior = options.get("task_prior")  # the drawn reach's prior does not apply
        self._setup_episode(truth, obs)
        self.robot.set_joints(self._ready_q)
        self.human.show(0)
        self._k = 0
        self._ready = True
        self._prior_now = prior
        self._win_hand[:] = self._start_fill
        self._win_valid[:] = 0.0
        self._last_joints[:] = self._true_joints[0]
        info = {
            "layout": self.layout.name,
            "start": int(truth.start),
            "task_prior": None if prior is None else np.asarray(prior, dtype=np.float64),
            "n_targets": self.layout.n_targets,
            "sensor": self.sensor.name,
            "dt_s": self.dt_s,
            "reach_duration_s": self._reach_end_s,
        }
        info["sensor_frames"] = self._deliver(0)
        self._separation()  # initial measurement (the robot at rest)
        info.update(self.task.info(self._query_m))
        return self._observation(), info

    def _setup_episode(self, truth: ReachTrajectory, obs: ReachTrajectory) -> None:
        lay = self.layout
        n = min(len(truth), len(obs))
        self._t = np.asarray(obs.t[:n] - obs.t[0], dtype=np.float64)
        meta = truth.meta
        self._body = BodyModel.from_height(
            float(meta.get("height_m", 1.75)), hand_side=meta.get("hand_side", lay.hand_side)
        )
        start = max(int(truth.start), 0)
        self._base = np.asarray(meta.get("base", lay.human_bases[start]), dtype=np.float64)
        self._elbow = float(meta.get("elbow_habit_rad", 0.0))
        hand = np.array(truth.hand[:n], dtype=np.float64)
        joints = truth.joints[:n] if truth.joints is not None else self._skeleton(hand).joints
        self._true_hand = hand
        self._true_joints = np.array(joints, dtype=np.float64)
        self._obs_hand = np.array(obs.hand[:n], dtype=np.float64)
        self._obs_joints = None if obs.joints is None else np.array(obs.joints[:n])
        self._res_hand = self._obs_hand - hand
        self._res_joints = None if self._obs_joints is None else self._obs_joints - joints
        self._n = n
        self._reach_end_s = float(self._t[-1])
        self._time_limit_s = self._reach_end_s + self.max_hold_s
        self._handover = False
        self._motion = None
        self._pelvis = pelvis_point(
            self._true_joints[0], self._base, lay.posture, self._body.hip_height_m(lay.posture)
        )
        self.human.set_motion(self._true_joints, self._pelvis, self._body.hand_side)
        self.task.reset(truth.target, self._reach_end_s)
        self._true_target = int(truth.target)
        self._start_fill = np.asarray(
            lay.starts[start] if truth.start >= 0 else lay.starts[0], dtype=np.float32
        )
        self._win_hand = np.zeros((self.window, 3), np.float32)
        self._win_valid = np.zeros(self.window, np.float32)
        self._last_joints = np.zeros((N_JOINTS, 3), np.float32)
        self._commit_onehot = np.zeros(self.layout.n_targets + 1, np.float32)
        self._commit_onehot[0] = 1.0

    def _skeleton(self, hand: np.ndarray):
        return skeleton_from_hand(
            hand, self._body, self._base, posture=self.layout.posture, elbow_habit_rad=self._elbow
        )

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        if not self._ready:
            raise RuntimeError("call reset() before step()")
        if not (type(action) is int and 0 <= action < self._n_actions) and (
            not self.action_space.contains(action)
        ):
            raise ValueError(f"action {action!r} not in {self.action_space} (0 = wait, k = commit)")
        self.task.begin_step()
        if self._accepting():
            self._apply(int(action))
        self.robot.advance()
        self._k += 1
        self._maybe_handover()
        self.human.show(self._k)
        self._separation()
        if self._k >= self._n - 1 and self.robot.moving:
            self.task.state.wait_s += self.dt_s
        terminated = self._k >= self._n - 1 and not self.robot.moving
        truncated = not terminated and self._k * self.dt_s >= self._time_limit_s - 1e-9
        if terminated or truncated:
            self._finish()
        info = self.task.info(self._query_m)
        info["sensor_frames"] = self._deliver(self._k)
        info["hand_path_m"] = self._path_length(self._k)
        return self._observation(), self.task.reward(), terminated, truncated, info

    # -- step pieces -----------------------------------------------------------------------------
    def _accepting(self) -> bool:
        return self._k < self._n - 1 and not self._handover

    def _apply(self, action: int) -> None:
        if action == 0:
            return
        target = action - 1
        if self.task.commit(target, float(self._t[self._k])):
            self.robot.plan_to(self._goal_q[target])
            self._commit_onehot[:] = 0.0
            self._commit_onehot[action] = 1.0

    def _maybe_handover(self) -> None:
        """Close the handover loop: the hand re-targets to the waiting gripper (MEDIRL)."""
        if (
            self.layout.kind != "handover"
            or self._handover
            or self.task.state.commitment != self._true_target
            or self._k >= self._n - 2
        ):
            return
        k, dt = self._k, self.dt_s
        # the person sees the robot heading for (or waiting at) the right handover point and ends
        # the reach there, arriving no earlier than the gripper
        meet = np.asarray(self.layout.robot_goals[self._true_target, :3], dtype=np.float64)
        robot_wait_s = self.robot.time_to_go_s
        bowl = self.layout.targets[self._true_target]
        h = self._true_hand
        if np.linalg.norm(h[k] - bowl) <= np.linalg.norm(meet - bowl):
            return  # the hand has already passed the handover point: it reaches all the way
        v0 = (h[k] - h[k - 1]) / dt if k >= 1 else np.zeros(3)
        a0 = (h[k] - 2 * h[k - 1] + h[k - 2]) / dt**2 if k >= 2 else np.zeros(3)
        dist = float(np.linalg.norm(meet - h[k]))
        v_along = float(v0 @ (meet - h[k])) / max(dist, 1e-9)
        if v_along > 0.05:
            # a quintic from speed v toward a point D away stops without overshoot for
            # T ≈ (5/3)·D/v (1 <= T·v/D <= 2.5 in the 1-D case)
            dur = float(np.clip(5.0 / 3.0 * dist / v_along, 0.2, 1.5))
        else:
            dur = fitts_duration_s(dist, 2.0 * float(self.layout.target_radius_m[0]))
        dur = max(dur, robot_wait_s + dt)
        m = max(2, math.ceil(dur / dt))
        pos, _ = minimum_jerk_retarget(h[k], v0, a0, meet, m * dt, np.arange(1, m + 1) * dt)
        hand = np.vstack([h[: k + 1], pos])
        motion = self._skeleton(hand)
        n = hand.shape[0]
        res_h = np.zeros((n, 3))
        r = min(n, self._res_hand.shape[0])
        res_h[:r] = self._res_hand[:r]
        self._res_hand = res_h  # sensor error per frame, padded to the new length
        self._obs_hand = hand + res_h
        if self._res_joints is not None:
            res_j = np.zeros((n, N_JOINTS, 3))
            res_j[:r] = self._res_joints[:r]
            self._res_joints = res_j
            self._obs_joints = motion.joints + res_j
        self._true_hand, self._true_joints, self._motion = hand, motion.joints, motion
        self._t = np.arange(n) * dt
        self._n = n
        self._handover = True
        self.human.set_motion(self._true_joints, self._pelvis, self._body.hand_side, start=k + 1)

    def _separation(self) -> bool:
        """Measure the robot–arm separation (m) and feed it to the task.

        In ``handover`` with the correct commitment the reaching arm is meant to meet the robot
        (the handover itself), so only the other arm's segments count; otherwise every arm and
        hand segment counts against every robot link.
        """
        d = self._measure_separation(prefilter=_SEPARATION_PREFILTER)
        self.task.observe_separation(d)
        self._last_separation_m = d
        return True

    def _measure_separation(self, prefilter: bool = True) -> float:
        """The separation (m, capped at the query range) between the robot and the counted arm
        segments. With `prefilter`, a segment is queried (`getClosestPoints`) only if a bounding
        sphere of a robot link comes within the query range of one of the segment's two
        bounding spheres (`spheres_near`): a skipped query could only have returned the cap, so
        the result is identical to the unfiltered one."""
        d = self._query_m
        sim, ruid = self.sim, self.robot.uid
        intended = (
            self.layout.kind == "handover" and self.task.state.commitment == self._true_target
        )
        reaching = self.human.reaching_uids
        near = None
        if prefilter:
            centers, radii = self.robot.bounding_spheres()
            h_centers, h_radii = self.human.arm_spheres()
            if self._near_radii is not h_radii:  # a new capsule set: new thresholds
                self._near_thr = sphere_thresholds(radii, h_radii, d + _SLACK_M)
                self._near_radii = h_radii
            near = spheres_near(centers, h_centers, self._near_thr)
        for i, uid in enumerate(self.human.arm_uids):
            if intended and uid in reaching:
                continue
            if near is not None and not (near[2 * i] or near[2 * i + 1]):
                continue
            d = min(d, sim.min_distance(ruid, uid, d))
        return d

    def _finish(self) -> None:
        n = self._n
        motion = self._motion or self._skeleton(self._true_hand[:n])
        pwl = physical_workload(motion, self._t[:n], self._body)
        self.task.finish(pwl, float(self._k * self.dt_s))

    def _path_length(self, k: int) -> float:
        """True hand path (m) over frames ``0..k`` (clamped to the reach).

        Segment lengths are computed once each (frames up to the current step never change;
        a new hand array, e.g. after a handover re-target, recomputes them) and summed with the
        same values and order as ``norm(diff(h)).sum()``, so the result is bit-identical."""
        m = min(k, self._n - 1)
        h = self._true_hand
        if h is not self._seg_src or self._seg.shape[0] < m:
            self._seg = np.zeros(max(2 * self._n, m, 1))
            self._seg_n = 0
            self._seg_src = h
        if self._seg_n == m - 1:  # the usual step: one new segment (same rounding as `norm`)
            x1, y1, z1 = h[m].tolist()
            x0, y0, z0 = h[m - 1].tolist()
            dx, dy, dz = x1 - x0, y1 - y0, z1 - z0
            self._seg[m - 1] = math.sqrt(dx * dx + dy * dy + dz * dz)
            self._seg_n = m
        elif self._seg_n < m:
            lo = self._seg_n
            self._seg[lo:m] = np.linalg.norm(np.diff(h[lo : m + 1], axis=0), axis=1)
            self._seg_n = m
        return float(self._seg[:m].sum()) if m > 0 else 0.0

    def _deliver(self, k: int) -> dict[str, np.ndarray]:
        """Sensor frames arriving at step `k` (one frame, none after the reach's end)."""
        with_joints = self.has_skeleton and self._obs_joints is not None
        if k >= self._n:
            frames = {"t": self._t[0:0].copy(), "hand": self._obs_hand[0:0].copy()}
            if with_joints:
                frames["joints"] = self._obs_joints[0:0].copy()
            return frames
        row = self._obs_hand[k]
        frames = {"t": self._t[k : k + 1].copy(), "hand": row[None].copy()}
        # update the observation window
        win_hand, win_valid = self._win_hand, self._win_valid
        win_hand[:-1] = win_hand[1:]
        win_valid[:-1] = win_valid[1:]
        x, y, z = row.tolist()
        if math.isfinite(x) and math.isfinite(y) and math.isfinite(z):
            win_hand[-1] = np.minimum(np.maximum(row, -10.0), 10.0)
            win_valid[-1] = 1.0
        else:
            win_valid[-1] = 0.0
        if with_joints:
            j = self._obs_joints[k]
            frames["joints"] = j[None].copy()
            if np.isfinite(j).all():
                self._last_joints[:] = np.minimum(np.maximum(j, -10.0), 10.0)
        return frames

    def _observation(self) -> Any:
        robot = self.robot
        parts = {
            "commitment": self._commit_onehot.copy(),
            "elapsed": np.array(
                [min(1.0, self._k * self.dt_s / self._time_limit_s)], dtype=np.float32
            ),
            "hand": self._win_hand.copy(),
            "hand_valid": self._win_valid.copy(),
        }
        if self.has_skeleton:
            parts["joints"] = self._last_joints.copy()
        if self._robot_obs_version != robot.pose_version:  # q, qd change only with a write
            # min/max == clip here (finite values, lower <= upper), without clip's overhead
            q = np.minimum(np.maximum(robot.q, robot.lower), robot.upper)
            qd = np.minimum(np.maximum(robot.qd, -PANDA_MAX_VELOCITY), PANDA_MAX_VELOCITY)
            self._robot_q32, self._robot_qd32 = q.astype(np.float32), qd.astype(np.float32)
            self._robot_obs_version = robot.pose_version
        parts["robot_q"] = self._robot_q32.copy()
        parts["robot_qd"] = self._robot_qd32.copy()
        if self.flatten:
            return np.concatenate([parts[k].ravel() for k in self._obs_keys])
        return parts

    # -- helpers for policies, tests and tools ---------------------------------------------------
    def oracle_action(self) -> int:
        """The correct commit action (true target + 1)."""
        return self._true_target + 1

    @property
    def true_hand_m(self) -> np.ndarray:
        """(3,) the person's true hand position now (m, world frame)."""
        return self._true_hand[min(self._k, self._n - 1)].copy()

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        lay = self.layout
        hb = lay.human_bases.mean(axis=0)
        cx = 0.5 * (hb[0] + lay.robot_base[0])
        span = abs(lay.robot_base[0] - hb[0])
        w, h = self.render_size
        return self.sim.render(
            w, h, target=(cx, 0.0, lay.table_height_m + 0.15), distance=1.2 + 0.9 * span,
            yaw_deg=-35.0, pitch_deg=-28.0,
        )  # fmt: skip

    def close(self) -> None:
        sim = getattr(self, "sim", None)
        if sim is not None:
            sim.close()
        self._ready = False
