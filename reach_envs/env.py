"""`ReachEnv`: the Gymnasium environment of every scene (one class, configured by the layout).

The env composes its parts: the reach source (`reach_envs.source`), the simulation
(`reach_envs.sim`) with the scene (`reach_envs.scene`), the robot (`reach_envs.robot`), the human
(`reach_envs.human`), the task's rewards (`reach_envs.task`) and the observation
(`reach_envs.observation`).
"""

from __future__ import annotations

import os
import warnings
from typing import Any, Literal

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from human_models.data import ReachDataset, ReachTrajectory
from human_models.layouts import LAYOUT_NAMES, Layout, get_layout
from human_models.reach_bounds import SLOWEST_SPEED_FACTOR, longest_reach_s
from human_models.sensors import SENSOR_NAMES, get_sensor
from reach_envs.human import HumanAgent
from reach_envs.observation import ObservationBuilder
from reach_envs.registration import EpisodeLimitWarning, registered_step_limit, steps_of
from reach_envs.robot import PandaRobot
from reach_envs.scene import build_scene, scene_behaviour, solve_goals
from reach_envs.sim import DISPLAY_VARIABLES, PyBulletSim, has_display
from reach_envs.source import ReachSource, load_dataset
from reach_envs.task import DEFAULT_MAX_HOLD_S, DEFAULT_SAFETY_MARGIN_M, ReachTask

RenderMode = Literal["human", "rgb_array"]
RENDER_MODES: tuple[str, ...] = ("human", "rgb_array")
SPLITS: tuple[str | None, ...] = (None, "train", "test")
#: The keys `ReachEnv.reset` accepts in ``options``.
RESET_OPTIONS: tuple[str, ...] = ("reach", "task_prior")
#: Range (m) of the robot–human distance queries: at least 0.3 m, twice the safety margin.
MIN_QUERY_RANGE_M = 0.3


def _check_display(render_mode: str | None) -> None:
    """``render_mode="human"`` without a display: a `ValueError` before PyBullet opens its GUI
    (which would end the whole process, with no exception)."""
    if render_mode == "human" and not has_display():
        raise ValueError(
            "render_mode='human' opens the PyBullet GUI, which needs a display, and none is set "
            f"(no {' or '.join(DISPLAY_VARIABLES)}; PyBullet would end the whole process): use "
            "render_mode='rgb_array' (render() returns images), or set DISPLAY (e.g. run under "
            "xvfb-run)"
        )


def _check_arguments(layout: str | Layout, sensor: str | None, render_mode: str | None) -> None:
    if not isinstance(layout, Layout) and layout not in LAYOUT_NAMES:
        raise ValueError(f"unknown scene layout {layout!r}; expected one of {LAYOUT_NAMES}")
    if render_mode not in (None, *RENDER_MODES):
        raise ValueError(
            f"unknown render_mode {render_mode!r}; expected None or one of {RENDER_MODES}"
        )
    if sensor is not None and not isinstance(sensor, str):
        raise ValueError(f"sensor must be a preset name in {SENSOR_NAMES}, got {sensor!r}")
    _check_display(render_mode)


def _reset_options(options: dict[str, Any] | None) -> dict[str, Any]:
    """`reset`'s `options` (keys `RESET_OPTIONS`; others: ``ValueError`` naming them)."""
    opts = dict(options or {})
    unknown = sorted(set(opts) - set(RESET_OPTIONS), key=str)
    if unknown:
        raise ValueError(
            f"unknown reset option(s) {unknown}; expected some of {RESET_OPTIONS} ('reach': the "
            "index of a dataset human_source's reach to replay, 'task_prior': the (K,) prior)"
        )
    return opts


def _check_episode_arguments(split: str | None, window: int, max_hold_s: float) -> None:
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; expected one of {SPLITS}")
    if window < 1:
        raise ValueError(f"window must be >= 1 frame, got {window}")
    if max_hold_s <= 0:
        raise ValueError(f"max_hold_s must be > 0 seconds, got {max_hold_s}")


def _warn_if_limit_cuts(layout: Layout, step_bound: int) -> None:
    """`EpisodeLimitWarning` when episodes of `step_bound` steps outlast the registered time
    limit of `layout`'s id."""
    limit = registered_step_limit(layout)
    if limit is not None and step_bound > limit:
        warnings.warn(
            f"episodes of this {layout.env_id} env can last {step_bound} steps, more than its "
            f"registered max_episode_steps={limit}: gym.make's TimeLimit would cut them before "
            f"their end rewards; pass max_episode_steps={step_bound} (or None) to gym.make",
            EpisodeLimitWarning,
            stacklevel=4,
        )


class ReachEnv(gym.Env):
    """Early intent prediction of a human reach beside a Franka Panda.

    ## Description
    A person (a capsule body driven by a synthesized or recorded 13-joint skeleton) reaches for
    one of K targets of a scene (`human_models.layouts`). The agent watches the sensor stream and
    decides, as early as it safely can, which target the reach is for; a commit sends the robot
    (PyBullet Franka Panda, kinematic, ruckig jerk-limited joint trajectories within the Panda's
    datasheet limits) to that target's robot goal ``layout.robot_goals[k]``: a complementary,
    conflict-free work place (``bins``/``assembly`` scenes; in ``sort_bins`` the robot works
    inside that bin, `SceneRules.work_height_m`) or the handover point (``handover``). A wrong
    commit can send the robot where the hand goes: conflicts are measured with PyBullet distance
    queries between the robot's links and the human's arms and hands.

    In ``handover`` the loop is closed (`reach_envs.scene.HandoverLoop`): once the robot heads
    for (or waits at) the *correct* handover point before the hand has passed it, the hand
    re-targets (minimum jerk from its current state) to that point, arriving no earlier than the
    gripper, so an early correct commit shortens the reach and lowers the physical workload; a
    wrong or late handover point leaves the person reaching all the way. While the commitment is
    correct the reaching arm's separation is not counted as a conflict (intended contact).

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
    - ``hand`` (W, 3): the last W observed hand positions, oldest first (after the reach's last
      frame, the reach's last W). Dropouts (NaN frames) are filled with the last valid
      observation (before any: the layout's nominal start).
    - ``hand_valid`` (W,): 1 where the row is a real observation, 0 where it was filled.
    - ``joints`` (13, 3): the latest observed skeleton (dropouts filled the same way); only
      when the human source has a skeleton.
    - ``robot_q`` (7,), ``robot_qd`` (7,): Panda joint positions (rad) and velocities (rad/s).

    ``info["sensor_frames"]`` carries the raw frames received since the previous call (see Info).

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

    Each term is in ``info["reward_terms"]`` and as ``info["r_<term>"]``. The spec's
    ``reward_threshold`` is 1.2: 80 % of the best return with the default weights (a correct
    commit at the reach's first frame, nothing lost to conflict, re-commit or workload:
    1.0 + 0.5): every commit correct, at 60 % of the reach without workload, or earlier.

    ## Info
    ``reset`` and every ``step`` return the same keys, each with the same type and shape (so
    Minari's ``DataCollector(record_infos=True)`` records them):

    - ``layout`` (str), ``n_targets`` (int), ``sensor`` (str), ``dt_s`` (float, s): the scene.
    - ``start`` (int): the reach's start index (-1 for free starts).
    - ``task_prior`` (K,) float64: the task prior of the reach's history in sequence scenes,
      uniform otherwise.
    - ``reach_duration_s`` (float): the reach's duration (s).
    - ``true_target``, ``commitment`` (int, -1 = none), ``correct``, ``conflict`` (bool).
    - ``decision_time_s``, ``decision_fraction`` (float, -1.0 before any commit).
    - ``min_separation_m`` (float): so far, capped at the distance-query range.
    - ``recommits``, ``near_misses`` (int).
    - ``pwl``, ``mwl``, ``ti`` (float, -1.0 until the episode's last step).
    - ``reward_terms`` (dict term -> float) and ``r_<term>`` (float): this step's terms.
    - ``hand_path_m`` (float): the true hand's path so far (m).
    - ``sensor_frames`` (dict): the frame that arrived with this step, ``t`` (1,) s since
      the reach start, ``hand`` (1, 3) m (NaN on dropouts), ``recorded`` (1,) bool and, with
      a skeleton, ``joints`` (1, 13, 3) m; after the reach's last frame, placeholders without
      data (NaN, ``recorded`` False) at the step's time, which predictors are not fed.

    ## Starting State
    The robot rests at a ready pose above the scene's robot goals; the person is at the first
    frame of a new reach (target, start, subject drawn from the env's RNG; in sequence scenes a
    step of a task sequence, with the task prior of its history in ``info["task_prior"]``).
    ``reset(options=...)`` takes ``"reach"`` (with a dataset ``human_source``: the index of the
    reach to replay, instead of one drawn) and ``"task_prior"`` (the (K,) prior of the reach's
    history, reported in ``info["task_prior"]``); any other key is refused.

    ## Episode End
    Terminated when the reach is over (its last frame, or the hand met the gripper) and the robot
    has stopped. Truncated when the time since the reach start exceeds the reach duration plus
    ``max_hold_s``. The spec's ``max_episode_steps`` bounds that from above
    (`reach_envs.registration.episode_step_bound`: the longest reach the scene synthesizes plus
    ``max_hold_s``, at the fastest sensor rate), so the env always ends an episode first. An
    env whose episodes could outlast it (longer recorded reaches, a larger ``max_hold_s``; its
    ``step_bound``) warns when made (`reach_envs.registration.EpisodeLimitWarning`), naming the
    ``max_episode_steps=`` to pass to ``gym.make``.

    ## Arguments

    - ``layout``: scene layout name (`human_models.layouts.LAYOUT_NAMES`) or a `Layout`.
    - ``sensor``: sensor preset (`human_models.sensors.SENSOR_NAMES`); default the layout's.
    - ``human_source``: ``"synth"`` (default), a `ReachDataset` or a path to a saved one.
    - ``observed``: with a `ReachDataset` source, the sensor's view of each of its reaches (a
      `ReachDataset` in the same order, e.g. a synthesized truth's noisy copy): the observation
      replayed instead of the recorded reach.
    - ``split``: with a dataset, ``None`` (all), ``"train"`` or ``"test"`` of
      ``dataset.split("random", seed=split_seed)``.
    - ``reward_weights``: mapping term -> weight (names in `reach_envs.task.REWARD_TERMS`).
    - ``safety_margin_m``: conflict threshold (default 0.10 m; ISO/TS 15066 SSM idea).
    - ``window``: W, hand frames in the observation (default 10).
    - ``flatten``: return a flat ``Box`` observation.
    - ``max_hold_s``: time allowed after the reach for the robot to finish (default 3.0 s).
    - ``n_subjects``: synthetic subject pool size (default 8).
    - ``render_mode``: ``None``, ``"rgb_array"`` or ``"human"`` (PyBullet GUI; needs a display:
      without ``DISPLAY`` or ``WAYLAND_DISPLAY`` it raises ``ValueError``, and
      ``metadata["render_modes"]`` lists only ``"rgb_array"``).

    ## Version History

    - v0: initial release.
    """

    # gymnasium's `Env.metadata`: an instance attribute with a class default (`gym.make` reads
    # the class's); each env sets its own in __init__, so it is not a ClassVar
    metadata: dict[str, Any] = {"render_modes": list(RENDER_MODES), "render_fps": 30}  # noqa: RUF012

    def __init__(
        self,
        layout: str | Layout = "handover",
        *,
        sensor: str | None = None,
        human_source: str | os.PathLike[str] | ReachDataset = "synth",
        observed: ReachDataset | None = None,
        split: Literal["train", "test"] | None = None,
        split_seed: int = 0,
        reward_weights: dict[str, float] | None = None,
        safety_margin_m: float = DEFAULT_SAFETY_MARGIN_M,
        window: int = 10,
        flatten: bool = False,
        max_hold_s: float = DEFAULT_MAX_HOLD_S,
        n_subjects: int = 8,
        render_mode: RenderMode | None = None,
        render_size: tuple[int, int] = (480, 360),
    ) -> None:
        _check_arguments(layout, sensor, render_mode)
        self.layout: Layout = get_layout(layout)
        self.sensor = get_sensor(sensor or self.layout.default_sensor)
        _check_episode_arguments(split, window, max_hold_s)
        if observed is not None and split is not None:
            raise ValueError("split cannot apply to observed: pass both datasets already split")
        self.task = ReachTask(reward_weights, safety_margin_m)
        self.dataset = load_dataset(human_source, self.layout, split, split_seed)
        self.source = ReachSource(
            self.layout, self.dataset, self.sensor, sensor is not None, n_subjects, observed
        )
        self.has_skeleton = self.source.has_skeleton
        self.rate_hz = self.source.rate_hz
        self.dt_s = 1.0 / self.rate_hz
        self.window, self.flatten = int(window), bool(flatten)
        self.max_hold_s = float(max_hold_s)
        self.render_mode = render_mode
        self.render_size = (int(render_size[0]), int(render_size[1]))
        # this env's render modes: without a display only "rgb_array" (so `check_env`, which
        # makes every listed mode, runs headless)
        modes = list(RENDER_MODES) if has_display() else ["rgb_array"]
        self.metadata = {**self.metadata, "render_modes": modes, "render_fps": round(self.rate_hz)}
        self.action_space: spaces.Discrete = spaces.Discrete(self.layout.n_targets + 1)
        self._n_actions = self.layout.n_targets + 1
        self._build_world(gui=render_mode == "human")
        self._query_m = max(MIN_QUERY_RANGE_M, 2.0 * self.task.safety_margin_m)
        self.observations = ObservationBuilder(
            self.layout.n_targets, self.window, self.has_skeleton, self.robot, self.flatten
        )
        self.dict_observation_space = self.observations.dict_space
        self.observation_space = self.observations.space
        self._k, self._ready, self._true_target = 0, False, 0
        self._reach_end_s = self._time_limit_s = 1.0
        self._start, self._prior = 0, self._uniform_prior()
        #: the most steps an episode of this env can take (its own end comes by then)
        self.step_bound = self._step_bound()
        _warn_if_limit_cuts(self.layout, self.step_bound)

    def _step_bound(self) -> int:
        if self.dataset is None:  # the bound's slowest person, or the pool's if slower
            slowest = max(p.speed_factor for p in self.source.subjects) / SLOWEST_SPEED_FACTOR
            reach_s = longest_reach_s(self.layout) * max(1.0, slowest) + 0.5 / self.rate_hz
            return steps_of(reach_s, self.max_hold_s, self.rate_hz)
        longest = max(float(tr.t[-1] - tr.t[0]) for tr in self.dataset)
        return steps_of(longest, self.max_hold_s, self.rate_hz)

    def _build_world(self, gui: bool) -> None:
        """The simulation with the scene, the robot at its ready pose, the human and the scene's
        behaviour (`goals`: the robot's joint goals, with their IK error)."""
        lay = self.layout
        self.sim = PyBulletSim(gui=gui)
        build_scene(self.sim, lay)
        self.robot = PandaRobot(self.sim, lay.robot_base, lay.robot_yaw_rad, self.dt_s)
        self.human = HumanAgent(self.sim, lay)
        self.goals = solve_goals(self.robot, lay)
        self.robot.set_joints(self.goals.ready_q)
        self.behaviour = scene_behaviour(lay, self.human, self.robot)

    # -- gym API ---------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        opts = _reset_options(options)
        truth, obs, prior = self.source.sample(self.np_random, opts.get("reach"))
        if "task_prior" in opts:
            prior = opts["task_prior"]
        self._begin_episode(truth, obs)
        self._start = int(truth.start)
        self._prior = self._uniform_prior() if prior is None else self._checked_prior(prior)
        self._measure_separation()  # initial measurement (the robot at rest)
        info = self._info()  # delivers the first frame to the observation
        return self._observation(), info

    def _uniform_prior(self) -> np.ndarray:
        return np.full(self.layout.n_targets, 1.0 / self.layout.n_targets)

    def _checked_prior(self, prior: Any) -> np.ndarray:
        p = np.asarray(prior, dtype=np.float64)
        k = self.layout.n_targets
        if p.shape != (k,):
            raise ValueError(f"options['task_prior'] must have shape ({k},), got {p.shape}")
        return p

    def _info(self) -> dict[str, Any]:
        """The info of `reset` and of every `step`: the same keys, types and shapes."""
        info: dict[str, Any] = {
            "layout": self.layout.name,
            "start": self._start,
            "task_prior": self._prior.copy(),
            "n_targets": self.layout.n_targets,
            "sensor": self.sensor.name,
            "dt_s": self.dt_s,
            "reach_duration_s": self._reach_end_s,
        }
        info.update(self.task.info(self._query_m))
        info["sensor_frames"] = self._deliver(self._k)
        info["hand_path_m"] = self.human.path_length_m(self._k)
        return info

    def _begin_episode(self, truth: ReachTrajectory, obs: ReachTrajectory) -> None:
        lay, human = self.layout, self.human
        human.begin(truth, obs)
        self._reach_end_s = float(human.t[-1])
        self._time_limit_s = self._reach_end_s + self.max_hold_s
        self.task.reset(truth.target, self._reach_end_s)
        self._true_target = int(truth.target)
        start = lay.starts[max(int(truth.start), 0)]  # free starts (-1): the nominal one
        self.observations.reset(np.asarray(start, dtype=np.float32), human.joints[0])
        self.robot.set_joints(self.goals.ready_q)
        human.show(0)
        self._k = 0
        self._ready = True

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
        self.behaviour.react(self.task.state.commitment, self._true_target, self._k, self.dt_s)
        self.human.show(self._k)
        self._measure_separation()
        terminated, truncated = self._episode_end()
        info = self._info()  # delivers this step's frame to the observation
        return self._observation(), self.task.reward(), terminated, truncated, info

    # -- step pieces -----------------------------------------------------------------------------
    def _accepting(self) -> bool:
        """Actions count before the reach's last frame, unless a re-target (handover) began."""
        return self._k < self.human.n_frames - 1 and not self.human.retargeted

    def _apply(self, action: int) -> None:
        if action == 0:
            return
        target = action - 1
        if self.task.commit(target, float(self.human.t[self._k])):
            self.robot.plan_to(self.goals.goal_q[target])
            self.observations.commit(action)

    def _measure_separation(self) -> None:
        """Feed the task the separation (m, capped at the query range) between the robot and
        the human's arm and hand capsules; during an intended contact (the handover) the
        reaching arm's capsules do not count."""
        intended = self.behaviour.intended_contact(self.task.state.commitment, self._true_target)
        uids = self.human.arm_uids(reaching_arm=not intended)
        d = self.sim.min_distance_to_any(self.robot.uid, uids, self._query_m)
        self.task.observe_separation(d)

    def _episode_end(self) -> tuple[bool, bool]:
        """(terminated, truncated); the episode's end terms on either; waiting time counted."""
        at_end = self._k >= self.human.n_frames - 1
        if at_end and self.robot.moving:
            self.task.state.wait_s += self.dt_s
        terminated = at_end and not self.robot.moving
        truncated = not terminated and self._k * self.dt_s >= self._time_limit_s - 1e-9
        if terminated or truncated:
            self.task.finish(self.human.physical_workload(), float(self._k * self.dt_s))
        return terminated, truncated

    def _deliver(self, k: int) -> dict[str, np.ndarray]:
        frames = self.human.deliver(k, with_joints=self.has_skeleton)
        self.observations.receive(frames)
        return frames

    def _observation(self) -> Any:
        return self.observations.observe(self.elapsed_fraction)

    # -- state for policies, tests and tools -----------------------------------------------------
    @property
    def frame(self) -> int:
        """The current step / sensor frame index k (0 after `reset`)."""
        return self._k

    @property
    def n_frames(self) -> int:
        """Frames of the current reach (a handover re-target changes it)."""
        return self.human.n_frames

    @property
    def true_target(self) -> int:
        """The human's target index in this episode."""
        return self._true_target

    @property
    def elapsed_fraction(self) -> float:
        """Time since the reach start over the time limit, in [0, 1]."""
        return min(1.0, self._k * self.dt_s / self._time_limit_s)

    def oracle_action(self) -> int:
        """The correct commit action (true target + 1)."""
        return self._true_target + 1

    @property
    def true_hand_m(self) -> np.ndarray:
        """(3,) the person's true hand position now (m, world frame)."""
        return self.human.hand_at(self._k)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        lay = self.layout
        hb = lay.human_bases.mean(axis=0)
        cx = 0.5 * (hb[0] + lay.robot_base[0])
        span = abs(lay.robot_base[0] - hb[0])
        w, h = self.render_size
        return self.sim.render(
            w,
            h,
            target=(cx, 0.0, lay.table_height_m + 0.15),
            distance=1.2 + 0.9 * span,
            yaw_deg=-35.0,
            pitch_deg=-28.0,
        )

    def close(self) -> None:
        sim = getattr(self, "sim", None)
        if sim is not None:
            sim.close()
        self._ready = False
