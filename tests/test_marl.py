"""Tests of `baselines.rl.marl` on a tiny deterministic PettingZoo parallel env (no PyBullet)."""

from __future__ import annotations

import functools
import math
from typing import Any, ClassVar

import numpy as np
import pytest
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.test import parallel_api_test

from baselines.rl.marl import (
    AgentView,
    frozen,
    legibility_experiment,
    legibility_reward,
    train_alternating,
)

pytestmark = pytest.mark.slow  # a learned human

torch.set_num_threads(1)


class LineReach(ParallelEnv):
    """Two targets at x = ±1; the hand starts at 0. The human knows the target; the robot sees the
    hand position and commits (0 wait, 1 → target 0 at -1, 2 → target 1 at +1).

    ``human="scripted"``: the hand waits at 0 for the first half of the episode, then moves to the
    target (an illegible reach); ``human="velocity"``: the human's action (m/s, clipped to ±1)
    moves the hand by ``0.25·a`` per step. Robot reward at the end: +1 correct (+0.5·(1 - decision
    fraction)), -1 wrong or none; the human's own reward: -|x - target| at the end."""

    metadata: ClassVar[dict[str, Any]] = {"name": "line_reach_v0", "render_modes": []}

    def __init__(self, human: str = "scripted", horizon: int = 8) -> None:
        if human not in ("scripted", "velocity"):
            raise ValueError(f"unknown human {human!r}; expected 'scripted' or 'velocity'")
        self.human, self.horizon = human, horizon
        self.possible_agents = ["human", "robot"]
        self.agents: list[str] = []
        self.render_mode = None
        self._rng = np.random.default_rng()

    @functools.cache  # noqa: B019 - pettingzoo convention, 2 agents
    def observation_space(self, agent: str) -> spaces.Box:
        n = 4 if agent == "human" else 5  # human: x, t, onehot(2); robot: x, t, commit(3)
        return spaces.Box(-2.0, 2.0, (n,), np.float32)

    @functools.cache  # noqa: B019
    def action_space(self, agent: str) -> spaces.Space:
        return spaces.Box(-1.0, 1.0, (1,), np.float32) if agent == "human" else spaces.Discrete(3)

    def _obs(self) -> dict[str, np.ndarray]:
        tt = self._t / self.horizon
        goal = np.eye(2)[self._target]
        com = np.eye(3)[self._commit + 1]
        return {
            "human": np.array([self._x, tt, *goal], np.float32),
            "robot": np.array([self._x, tt, *com], np.float32),
        }

    def _infos(self) -> dict[str, dict[str, Any]]:
        frac = self._dt / self.horizon if self._commit >= 0 else -1.0
        robot = {
            "correct": self._commit == self._target,
            "decision_time_s": self._dt if self._commit >= 0 else -1.0,
            "decision_fraction": frac,
            "r_correct": self._terms[0],
            "r_early": self._terms[1],
        }
        return {"human": {"target": self._target}, "robot": robot}

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.agents = list(self.possible_agents)
        self._target = int(self._rng.integers(2))
        self._x, self._t, self._commit, self._dt = 0.0, 0, -1, math.nan
        self._terms = (0.0, 0.0)
        return self._obs(), self._infos()

    def step(self, actions: dict[str, Any]):
        a = int(actions["robot"])
        if a > 0 and a - 1 != self._commit:
            self._commit, self._dt = a - 1, float(self._t)
        goal = 2.0 * self._target - 1.0
        if self.human == "scripted":
            if self._t >= self.horizon // 2:
                self._x += 0.25 * goal
        else:
            self._x += 0.25 * float(np.clip(np.asarray(actions["human"]).ravel()[0], -1, 1))
        self._x = float(np.clip(self._x, -2.0, 2.0))
        self._t += 1
        done = self._t >= self.horizon
        self._terms = (0.0, 0.0)
        r_h = 0.0
        if done:
            ok = self._commit == self._target
            self._terms = (1.0, 0.5 * (1.0 - self._dt / self.horizon)) if ok else (-1.0, 0.0)
            r_h = -abs(self._x - goal)
        rewards = {"human": r_h, "robot": float(sum(self._terms))}
        terms = {a: done for a in self.agents}
        truncs = {a: False for a in self.agents}
        obs, infos = self._obs(), self._infos()
        if done:
            self.agents = []
        return obs, rewards, terms, truncs, infos


def test_fake_parallel_env_is_valid() -> None:
    parallel_api_test(LineReach("velocity"), num_cycles=20)


def test_agent_view_spaces_and_frozen_other() -> None:
    calls = []

    def human(obs: np.ndarray) -> np.ndarray:
        calls.append(obs)
        return np.array([1.0], np.float32)

    view = AgentView(lambda: LineReach("velocity"), "robot", {"human": human})
    assert view.action_space == spaces.Discrete(3) and view.observation_space.shape == (5,)
    obs, _ = view.reset(seed=0)
    for _ in range(8):
        obs, r, term, trunc, info = view.step(0)
    assert term and not trunc and len(calls) == 8
    assert obs[0] == pytest.approx(2.0)  # the frozen human pushed right every step, clipped at 2
    assert r == -1.0 and info["decision_time_s"] == -1.0  # never committed
    with pytest.raises(ValueError, match="can only set the policy of"):
        view.set_policy("robot", human)
    with pytest.raises(ValueError, match="unknown agent"):
        AgentView(lambda: LineReach(), "ghost")
    with pytest.raises(ValueError, match="no frozen policy"):
        AgentView(lambda: LineReach(), "robot").reset(seed=0)


def test_legibility_reward_pays_robot_terms() -> None:
    f = legibility_reward(2.0)
    assert f(-0.5, {}, {"r_correct": 1.0, "r_early": 0.25}) == pytest.approx(-0.5 + 2.5)
    with pytest.raises(ValueError):
        legibility_reward(-1.0)


def test_learned_human_becomes_legible() -> None:
    """Against the scripted (illegible) human the robot cannot be right before half the episode;
    the co-trained human learns to give its target away, and the robot then decides earlier."""
    hp = {"n_steps": 256, "batch_size": 64, "learning_rate": 3e-3, "n_epochs": 5}
    rep = legibility_experiment(
        lambda mode: LineReach(mode), rounds=2, steps_per_round=2560, episodes=40, hyperparams=hp
    )
    scripted, learned = rep["robot_vs_scripted"], rep["robot_vs_learned_human"]
    assert learned["accuracy"]["mean"] >= 0.9
    assert learned["decision_fraction"]["hi"] < scripted["decision_fraction"]["lo"], rep
    # against the scripted human the hand moves at t = 4 of 8: at best the robot guesses at t = 0
    # and re-commits at t = 5 when wrong, so its mean decision fraction is >= (0 + 5/8) / 2
    assert scripted["decision_fraction"]["mean"] >= 0.3


def test_train_alternating_returns_models() -> None:
    human, robot = train_alternating(
        lambda: LineReach("velocity"),
        rounds=1,
        steps_per_round=256,
        hyperparams={"n_steps": 128, "batch_size": 64},
    )
    act = frozen(robot)(np.zeros(5, np.float32))
    assert int(act) in (0, 1, 2)
    assert frozen(human)(np.zeros(4, np.float32)).shape == (1,)
    with pytest.raises(ValueError, match="rounds"):
        train_alternating(lambda: LineReach("velocity"), rounds=0)
