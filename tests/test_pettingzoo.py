"""PettingZoo human + robot env: PettingZoo's whole test set (API, seed, max_cycles, state,
render), both human modes, AEC."""

from __future__ import annotations

import numpy as np
import pytest
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)

import reach_envs
from reach_envs import multiagent
from reach_envs.sim import has_display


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


def test_aec_api_and_seed():
    env = reach_envs.aec_env("grid_2x2")
    try:
        api_test(env, num_cycles=40)
    finally:
        env.close()
    seed_test(lambda: reach_envs.aec_env("sort_bins"), num_cycles=20)


def test_max_cycles_truncates_every_agent():
    """PettingZoo's `max_cycles_test` on the module's `parallel_env` and `env` (4 cycles), and
    the truncation flag itself."""
    max_cycles_test(multiagent)
    env = multiagent.parallel_env("sort_bins", max_cycles=3)
    try:
        env.reset(seed=0)
        for _ in range(2):
            *_, trunc, _ = env.step({"robot": 0})
            assert not any(trunc.values())
        *_, trunc, _ = env.step({"robot": 0})
        assert all(trunc.values()) and env.agents == []
    finally:
        env.close()
    with pytest.raises(ValueError, match="max_cycles"):
        multiagent.parallel_env("sort_bins", max_cycles=0)


def test_state_is_both_observations():
    aec, par = reach_envs.aec_env("handover"), reach_envs.parallel_env("handover")
    try:
        state_test(aec, par, num_cycles=10)
        obs, _ = par.reset(seed=3)
        state = par.state()
        assert state.dtype == np.float32 and par.state_space.contains(state)
        np.testing.assert_array_equal(state, np.concatenate([obs["human"], obs["robot"]]))
        obs, *_ = par.step({"robot": 0, "human": np.zeros(3)})
        np.testing.assert_array_equal(par.state(), np.concatenate([obs["human"], obs["robot"]]))
    finally:
        aec.close()
        par.close()


def test_render_rgb_array_headless():
    """PettingZoo's `render_test`: its first env (``render_mode="human"``) only reads the
    metadata; headless, it is built without a renderer, and every listed mode is rendered."""
    made = []

    def env_fn(render_mode=None):
        if render_mode == "human" and not has_display():
            render_mode = None
        e = reach_envs.aec_env("sort_bins", render_mode=render_mode)
        made.append(e)
        return e

    try:
        render_test(env_fn)
    finally:
        for e in made:
            e.close()
    assert made[-1].render_mode == "rgb_array"
