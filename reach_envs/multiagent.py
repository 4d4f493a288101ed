"""PettingZoo version: the human and the robot are both agents (`ReachParallelEnv`, `aec_env`).

The robot agent is the Gymnasium env's decision maker (flat observation, ``Discrete(K + 1)``);
it does not know the target. The human knows its target and either follows the synthesized or
recorded reach (``human="scripted"``, its action is ignored) or moves its hand with a velocity
command (``human="velocity"``: (3,) m/s, world frame, clipped to `HUMAN_MAX_SPEED_M_S`).
Both get the cooperative team reward (the env's reward); the individual terms are in ``info``.
``max_cycles`` truncates an episode after that many steps (PettingZoo's convention); ``state()``
is the global state (`ReachParallelEnv.state_space`: the human's and the robot's observations).
`parallel_env` and `env` are PettingZoo's module-level constructors.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from human_models.layouts import LAYOUT_NAMES
from reach_envs.env import RESET_OPTIONS, ReachEnv

#: Peak hand speed of fast adult reaching (m/s); minimum-jerk reaches of 0.3–0.9 m in ~1 s peak
#: near 1.9 × the mean speed, i.e. ~1–1.7 m/s (Flash & Hogan 1985).
HUMAN_MAX_SPEED_M_S = 2.0
HUMAN_MODES: tuple[str, ...] = ("scripted", "velocity")
AGENTS: tuple[str, ...] = ("human", "robot")


class ReachParallelEnv(ParallelEnv):
    """Human + robot parallel env of one scene.

    Args:
        scene: layout name (`human_models.layouts.LAYOUT_NAMES`).
        human: ``scripted`` or ``velocity``.
        max_cycles: truncate every agent after this many steps (None: the env's own episode
            end only).
        **env_kwargs: passed to `ReachEnv` (sensor, reward_weights, ...; ``flatten`` is forced).
    """

    metadata = {"name": "reach_envs_v0", "render_modes": ["rgb_array"], "is_parallelizable": True}  # noqa: RUF012 - PettingZoo convention

    def __init__(
        self,
        scene: str = "handover",
        human: Literal["scripted", "velocity"] = "scripted",
        max_cycles: int | None = None,
        **env_kwargs: Any,
    ) -> None:
        if max_cycles is not None and max_cycles < 1:
            raise ValueError(f"max_cycles must be >= 1 step (or None), got {max_cycles}")
        if scene not in LAYOUT_NAMES:
            raise ValueError(f"unknown scene {scene!r}; expected one of {LAYOUT_NAMES}")
        if human not in HUMAN_MODES:
            raise ValueError(f"unknown human mode {human!r}; expected one of {HUMAN_MODES}")
        env_kwargs["flatten"] = True
        self.env = ReachEnv(scene, **env_kwargs)
        self.human_mode = human
        self.max_cycles = max_cycles
        self._cycles = 0
        self.render_mode = self.env.render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        k = self.env.layout.n_targets
        self._n_targets = k
        big = np.float32(10.0)
        human_box = spaces.Box(-big, big, (3 + 3 + k + 7 + 1,), np.float32)
        robot_box = self.env.observation_space
        assert isinstance(robot_box, spaces.Box)  # flatten=True: one Box
        self._spaces_obs: dict[str, spaces.Space[Any]] = {"human": human_box, "robot": robot_box}
        v = np.float32(HUMAN_MAX_SPEED_M_S)
        self._spaces_act = {
            "human": spaces.Box(-v, v, (3,), np.float32),
            "robot": self.env.action_space,
        }
        #: the global state: the human's observation, then the robot's (`state`)
        self.state_space = spaces.Box(
            np.concatenate([human_box.low, robot_box.low]),
            np.concatenate([human_box.high, robot_box.high]),
            dtype=np.float32,
        )
        self._robot_obs = np.zeros(robot_box.shape, np.float32)

    def observation_space(self, agent: str) -> spaces.Space:
        return self._spaces_obs[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self._spaces_act[agent]

    def state(self) -> np.ndarray:
        """The global state (`state_space`): the human's observation (its true hand and
        target) followed by the robot's, float32."""
        return np.concatenate([self._human_obs(), self._robot_obs]).astype(np.float32)

    def _human_obs(self) -> np.ndarray:
        """The human's observation: its true hand (3,) m, its target's centre (3,) m, the
        target's one-hot (K,), the robot's joints (7,) rad and the elapsed fraction (1,)."""
        u = self.env
        onehot = np.zeros(self._n_targets, np.float32)
        onehot[u.true_target] = 1.0
        return np.concatenate(
            [
                np.clip(u.true_hand_m, -10, 10).astype(np.float32),
                u.layout.targets[u.true_target].astype(np.float32),
                onehot,
                np.clip(u.robot.q, -10, 10).astype(np.float32),
                np.array([u.elapsed_fraction], np.float32),
            ]
        )

    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, Any], dict[str, dict]]:
        """PettingZoo's reset; the `options` the single-agent env takes (`RESET_OPTIONS`) go to
        it, any other key is the caller's and left alone (PettingZoo's API test sends one)."""
        mine = {k: v for k, v in (options or {}).items() if k in RESET_OPTIONS}
        obs, info = self.env.reset(seed=seed, options=mine)
        self.agents = list(AGENTS)
        self._cycles, self._robot_obs = 0, obs
        for agent in AGENTS:
            self._spaces_act[agent].seed(None if seed is None else seed + AGENTS.index(agent))
        return {"human": self._human_obs(), "robot": obs}, {"human": dict(info), "robot": info}

    def _move_hand(self, velocity: np.ndarray) -> None:
        """Velocity mode: the next true hand frame (and every later one) from the command."""
        v = np.clip(np.asarray(velocity, np.float64), -HUMAN_MAX_SPEED_M_S, HUMAN_MAX_SPEED_M_S)
        self.env.human.steer(self.env.frame, v, self.env.dt_s)

    def step(self, actions: dict[str, Any]):
        if not self.agents:
            raise RuntimeError("call reset() first; the episode is over")
        if self.human_mode == "velocity" and "human" in actions:
            self._move_hand(actions["human"])
        obs, reward, term, trunc, info = self.env.step(int(actions.get("robot", 0)))
        self._cycles += 1
        self._robot_obs = obs
        trunc = trunc or (self.max_cycles is not None and self._cycles >= self.max_cycles)
        observations = {"human": self._human_obs(), "robot": obs}
        rewards = dict.fromkeys(self.agents, float(reward))
        terminations = dict.fromkeys(self.agents, bool(term))
        truncations = dict.fromkeys(self.agents, bool(trunc))
        infos = {"human": dict(info), "robot": info}
        if term or trunc:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()


def aec_env(scene: str = "handover", **kwargs: Any) -> AECEnv:
    """The AEC version of `ReachParallelEnv` via `pettingzoo.utils.conversions.parallel_to_aec`."""
    return parallel_to_aec(ReachParallelEnv(scene=scene, **kwargs))


def parallel_env(scene: str = "handover", **kwargs: Any) -> ReachParallelEnv:
    """PettingZoo's module-level parallel constructor: `ReachParallelEnv`."""
    return ReachParallelEnv(scene=scene, **kwargs)


#: PettingZoo's module-level AEC constructor (`aec_env`).
env = aec_env
