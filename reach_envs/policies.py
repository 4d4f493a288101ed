"""Scripted robot policies of the envs (render, datasets, references) and the policy protocol.

A policy is called like the leaderboard's reference policies: ``reset(info)`` with the info of
``env.reset`` and ``policy(obs, info) -> action`` with the last observation and info. The
scripted ones read the env's truth (the true target), so they are references, not predictors.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol, cast

import gymnasium as gym
import numpy as np

if TYPE_CHECKING:
    from reach_envs.env import ReachEnv

#: The scripted policies: ``oracle`` commits to the true target at the first step, ``wait``
#: never commits, ``random`` commits once to a uniformly drawn target at a uniformly drawn step
#: of the reach's first half.
SCRIPTED_POLICIES: tuple[str, ...] = ("oracle", "wait", "random")


class Policy(Protocol):
    """A robot policy over an env's observations and infos."""

    def reset(self, info: dict[str, Any]) -> None:
        """Start an episode with the info of ``env.reset``."""

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        """The action after observation `obs` and info `info`."""


class ScriptedPolicy:
    """One of `SCRIPTED_POLICIES` acting in `env` (a reach-envs env or a wrapper of one).

    Args:
        name: ``oracle``, ``wait`` or ``random``.
        env: the env whose truth the policy reads (``env.unwrapped``: a `ReachEnv`).
        seed: seed of the ``random`` policy's draws (one stream over all episodes).
    """

    def __init__(self, name: str, env: gym.Env, seed: int = 0) -> None:
        if name not in SCRIPTED_POLICIES:
            raise ValueError(f"unknown policy {name!r}; expected one of {SCRIPTED_POLICIES}")
        self.name = name
        self.env = cast("ReachEnv", env.unwrapped)
        self.rng = np.random.default_rng(seed)
        self._k = self._commit_at = self._action = 0

    def reset(self, info: dict[str, Any]) -> None:
        u = self.env
        self._k = 0
        self._commit_at = int(self.rng.integers(0, max(2, u.n_frames // 2)))
        self._action = int(self.rng.integers(1, u.action_space.n))

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        k, self._k = self._k, self._k + 1
        if self.name == "oracle":
            return self.env.oracle_action() if k == 0 else 0
        if self.name == "random":
            return self._action if k == self._commit_at else 0
        return 0
