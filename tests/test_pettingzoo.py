"""PettingZoo human + robot env: PettingZoo's own API and seed tests, both human modes, AEC."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test, parallel_seed_test

import reach_envs


@pytest.mark.parametrize("human", ["scripted", "velocity"])
def test_parallel_api(human):
    env = reach_envs.parallel_env("handover", human=human)
    try:
        parallel_api_test(env, num_cycles=60)
    finally:
        env.close()


def test_parallel_seed():
    made = []

    def env_fn():
        e = reach_envs.parallel_env("sort_bins")
        made.append(e)
        return e

    try:
        parallel_seed_test(env_fn, num_cycles=30)
    finally:
        for e in made:
            e.close()


def test_velocity_human_moves_its_hand_and_team_reward_is_shared():
    env = reach_envs.parallel_env("handover", human="velocity")
    try:
        obs, _ = env.reset(seed=0)
        h0 = obs["human"][:3].copy()
        for _ in range(3):
            obs, rew, *_ = env.step({"human": np.array([1.0, 0.0, 0.0]), "robot": 0})
            assert rew["human"] == rew["robot"]
        dx = obs["human"][0] - h0[0]
        assert dx == pytest.approx(3 * env.env.dt_s * 1.0, abs=1e-5)
        # the robot observation sees the moved hand (window last row, up to sensor noise)
        obs, *_ = env.step({"human": np.array([9.0, 0.0, 0.0]), "robot": 0})  # clipped to 2 m/s
        assert obs["human"][0] - h0[0] == pytest.approx(env.env.dt_s * 5.0, abs=1e-5)
    finally:
        env.close()


def test_aec_env_runs_an_episode():
    env = reach_envs.aec_env("grid_2x2")
    try:
        env.reset(seed=0)
        steps = 0
        for agent in env.agent_iter(max_iter=400):
            _, _, term, trunc, _ = env.last()
            action = None if (term or trunc) else env.action_space(agent).sample()
            env.step(action)
            steps += 1
        assert steps > 2
    finally:
        env.close()


def test_bad_scene_and_mode():
    with pytest.raises(ValueError, match="handover"):
        reach_envs.parallel_env("kitchen")
    with pytest.raises(ValueError, match="scripted"):
        reach_envs.parallel_env("handover", human="ghost")
