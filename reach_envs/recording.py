"""Recording what an env does under a policy: `StepRecorder` keeps one episode's steps (and
frames), `under_stack` puts it right above the ``gym.make`` env of a wrapper stack, and
`run_episode` plays a policy to the episode's end.

A stack (a trained run's observation and action wrappers) decides at its top; the recorder
below it sees the env's own observations, actions, rewards and infos, one per env step, as a
dataset of the env (`gym.make(env.spec)`) must hold them.
"""

from __future__ import annotations

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, cast

import gymnasium as gym
import numpy as np
from gymnasium.wrappers import OrderEnforcing, PassiveEnvChecker, TimeLimit

from reach_envs.policies import Policy

#: The wrappers `gym.make` puts around an env (the "base" of a stack ends at the first one).
MAKE_WRAPPERS: tuple[type, ...] = (TimeLimit, OrderEnforcing, PassiveEnvChecker)


@dataclass
class Episode:
    """One recorded episode: the reset's observation and info, then one entry per step.

    ``observations`` and ``infos`` have ``len(actions) + 1`` entries (the reset's first)."""

    seed: int | None
    observations: list[Any] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    actions: list[int] = field(default_factory=list)
    rewards: list[float] = field(default_factory=list)
    terminations: list[bool] = field(default_factory=list)
    truncations: list[bool] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)

    @property
    def total_reward(self) -> float:
        return float(sum(self.rewards))

    def __len__(self) -> int:
        return len(self.actions)


class StepRecorder(gym.Wrapper):
    """Keeps every step of the current episode in `episode` (copies: wrappers above may change
    what they are handed); with `render_every` = n, also ``env.render()`` after the reset, every
    n-th step and the last one (``render_mode="rgb_array"``)."""

    def __init__(self, env: gym.Env, render_every: int | None = None) -> None:
        super().__init__(env)
        if render_every is not None and render_every < 1:
            raise ValueError(f"render_every must be >= 1 step, got {render_every}")
        self.render_every = render_every
        self.episode = Episode(seed=None)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(seed=seed, options=options)
        self.episode = Episode(seed=seed, observations=[copy.deepcopy(obs)])
        self.episode.infos.append(copy.deepcopy(info))
        if self.render_every is not None:
            self.episode.frames.append(self._frame())
        return obs, info

    def step(self, action: Any) -> tuple[Any, Any, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        ep = self.episode
        ep.observations.append(copy.deepcopy(obs))
        ep.infos.append(copy.deepcopy(info))
        ep.actions.append(int(action))
        ep.rewards.append(float(reward))
        ep.terminations.append(bool(terminated))
        ep.truncations.append(bool(truncated))
        every = self.render_every
        if every is not None and (len(ep) % every == 0 or terminated or truncated):
            ep.frames.append(self._frame())
        return obs, reward, terminated, truncated, info

    def _frame(self) -> np.ndarray:
        # gymnasium types render() for every mode; with "rgb_array" it is one (h, w, 3) image
        return cast(np.ndarray, self.env.render())


def under_stack(stack: gym.Env, wrap: Callable[[gym.Env], gym.Env]) -> gym.Env:
    """`stack` with its ``gym.make`` env (the first `MAKE_WRAPPERS` wrapper or the bare env
    from the top) replaced by ``wrap(that env)``; returns the new top (``wrap(stack)`` when
    `stack` is itself a ``gym.make`` env)."""
    outer, node = None, stack
    while isinstance(node, gym.Wrapper) and not isinstance(node, MAKE_WRAPPERS):
        outer, node = node, node.env
    if outer is None:
        return wrap(stack)
    outer.env = wrap(node)
    return stack


def run_episode(
    env: gym.Env, policy: Policy, seed: int | None = None, max_steps: int = 100_000
) -> int:
    """Play `policy` in `env` from ``reset(seed=seed)`` to the episode's end; the steps taken.
    `RuntimeError` if the episode has not ended after `max_steps`."""
    obs, info = env.reset(seed=seed)
    policy.reset(info)
    for k in range(1, max_steps + 1):
        obs, _, terminated, truncated, info = env.step(policy(obs, info))
        if terminated or truncated:
            return k
    raise RuntimeError(f"the episode did not end within {max_steps} steps")
