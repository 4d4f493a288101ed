"""The end-of-episode workload is computed once per executed reach and process
(`reach_envs.human._PWL_CACHE`): a replayed reach gets the PWL a fresh computation gives, and
any change to what the PWL is computed from is a new computation."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import reach_envs.human as human_mod
from human_models.data import ReachDataset
from human_models.synthesis import synthesize

ENV_ID = "ReachEnvs/Grid2x2-v0"


@pytest.fixture()
def env_and_calls(monkeypatch: pytest.MonkeyPatch) -> tuple[Any, list[int]]:
    """An env replaying three reaches, with an empty cache and a count of skeleton solves."""
    truth = synthesize("grid_2x2", n_per_class=1, subjects=2, seed=5, rate_hz=30.0)
    env = gym.make(ENV_ID, human_source=truth, observed=ReachDataset(list(truth), truth.layout))
    monkeypatch.setattr(human_mod, "_PWL_CACHE", type(human_mod._PWL_CACHE)())
    calls: list[int] = []
    solve = human_mod.HumanAgent.skeleton

    def counted(self: Any, hand: np.ndarray) -> Any:
        calls.append(len(hand))
        return solve(self, hand)

    monkeypatch.setattr(human_mod.HumanAgent, "skeleton", counted)
    return env, calls


def _pwl(env: Any, reach: int, commit_at: int = 3) -> float:
    """The PWL of an episode replaying `reach` with a commit to target 0 at step `commit_at`."""
    env.reset(seed=0, options={"reach": reach})
    k, done, info = 0, False, {}
    while not done:
        _, _, te, tr, info = env.step(1 if k == commit_at else 0)
        k, done = k + 1, te or tr
    return float(info["pwl"])


def test_a_replayed_reach_gets_the_fresh_pwl_without_solving_again(env_and_calls: Any) -> None:
    env, calls = env_and_calls
    first = _pwl(env, 0)
    assert len(calls) == 1
    again = _pwl(env, 0, commit_at=9)  # another policy, the same executed reach
    assert len(calls) == 1 and again == first
    human_mod._PWL_CACHE.clear()
    assert _pwl(env, 0) == first and len(calls) == 2  # what a fresh computation gives


def test_another_reach_or_body_is_computed_anew(env_and_calls: Any) -> None:
    env, calls = env_and_calls
    a, b = _pwl(env, 0), _pwl(env, 1)
    assert len(calls) == 2 and a != b
    human = env.unwrapped.human
    key = human._workload_key(human.n_frames)
    human.elbow_habit_rad += 0.1  # anything the skeleton depends on changes the key
    assert human._workload_key(human.n_frames) != key
