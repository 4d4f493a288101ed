"""Gymnasium envs of every scene: checkers, determinism, lifecycle, contracts, physics properties.

Envs are built inside the tests (never at collection time) and closed after.
"""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from gymnasium.utils.env_checker import check_env

import reach_envs
from human_models.data import JOINT_NAMES
from human_models.sensors import get_sensor
from human_models.synthesis import synthesize

IDS = reach_envs.ENV_IDS
HAND_R = JOINT_NAMES.index("hand_r")
STEP_KEYS = {
    "true_target",
    "decision_time_s",
    "decision_fraction",
    "correct",
    "conflict",
    "min_separation_m",
    "pwl",
    "mwl",
    "ti",
    "reward_terms",
    "r_correct",
    "r_early",
    "r_conflict",
    "r_recommit",
    "r_ergo",
    "sensor_frames",
    "hand_path_m",
    "layout",
    "start",
    "task_prior",
    "n_targets",
    "sensor",
    "dt_s",
    "reach_duration_s",
}


def _rollout(env, seed: int, n: int = 25, action_seed: int = 0):
    rng = np.random.default_rng(action_seed)
    obs, info = env.reset(seed=seed)
    out = [(obs, 0.0, info["sensor_frames"]["hand"].copy())]
    for _ in range(n):
        a = int(rng.integers(env.action_space.n)) if rng.random() < 0.2 else 0
        obs, r, te, tr, info = env.step(a)
        out.append((obs, r, info["sensor_frames"]["hand"].copy()))
        if te or tr:
            break
    return out


def _run_episode(env, policy):
    """Run to the end; `policy(k, env)` gives the action at step k. Returns the last info."""
    env.reset(seed=env._test_seed)
    k, done, info = 0, False, {}
    while not done:
        _, _, te, tr, info = env.step(policy(k, env.unwrapped))
        k += 1
        done = te or tr
    return info


def test_ids_come_from_the_scene_table():
    from human_models.layouts import SCENES

    assert IDS == tuple(s.env_id for s in SCENES)
    for s in SCENES:
        spec = gym.spec(s.env_id)
        assert spec.entry_point == "reach_envs.env:ReachEnv"
        assert spec.kwargs == {"layout": s.layout}


@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_check_env_without_warnings(env_id):
    env = gym.make(env_id)
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(env.unwrapped, skip_render_check=True)
        msgs = [str(w.message) for w in caught]
        assert msgs == [], msgs
    finally:
        env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_sb3_check_env_flat_and_dict(env_id):
    from stable_baselines3.common.env_checker import check_env as sb3_check

    env = gym.make(env_id, flatten=True)
    try:
        assert isinstance(env.observation_space, spaces.Box)
        sb3_check(env.unwrapped, warn=True)
    finally:
        env.close()
    env = gym.make(env_id)
    try:
        sb3_check(env.unwrapped, warn=False)
    finally:
        env.close()


@pytest.mark.parametrize("env_id", IDS)
def test_same_seed_same_rollout_different_seed_different_reach(env_id):
    a, b = gym.make(env_id), gym.make(env_id)
    try:
        ra, rb = _rollout(a, seed=3), _rollout(b, seed=3)
        assert len(ra) == len(rb)
        for (oa, rwa, ha), (ob, rwb, hb) in zip(ra, rb, strict=True):
            for key in oa:
                np.testing.assert_array_equal(oa[key], ob[key])
            assert rwa == rwb
            np.testing.assert_array_equal(ha, hb)
        rc = _rollout(b, seed=4)
        first_a = np.concatenate([h for *_, h in ra[:10]])
        first_c = np.concatenate([h for *_, h in rc[:10]])
        assert first_a.shape != first_c.shape or not np.allclose(first_a, first_c, equal_nan=True)
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("env_id", IDS)
def test_flatten_matches_gymnasium_flatten(env_id):
    env_d, env_f = gym.make(env_id), gym.make(env_id, flatten=True)
    try:
        od, _ = env_d.reset(seed=1)
        of, _ = env_f.reset(seed=1)
        flat = spaces.flatten(env_d.observation_space, od)
        np.testing.assert_array_equal(flat, of)
        assert env_f.observation_space.contains(of)
    finally:
        env_d.close()
        env_f.close()


@pytest.mark.parametrize("env_id", IDS)
def test_oracle_commit_at_first_step_is_correct_and_conflict_free(env_id):
    env = gym.make(env_id)
    try:
        for seed in range(8):
            env._test_seed = seed
            info = _run_episode(env, lambda k, u: u.oracle_action() if k == 0 else 0)
            assert info["correct"], (env_id, seed)
            assert not info["conflict"], (env_id, seed, info["min_separation_m"])
            assert info["r_correct"] == 1.0
            assert info["r_early"] == pytest.approx(0.5)  # committed at t = 0
            assert info["decision_time_s"] == 0.0
            for key in ("pwl", "mwl", "ti"):
                assert math.isfinite(info[key])
    finally:
        env.close()


def test_wrong_bin_commit_in_sort_bins_is_a_measured_conflict():
    env = gym.make("ReachEnvs/SortBins-v0")
    u = env.unwrapped
    lay = u.layout
    try:
        hits = 0
        for seed in range(30):
            _, info = env.reset(seed=seed)
            true = info["true_target"]
            # a wrong target whose work place is the human's own bin
            place = np.linalg.norm(lay.robot_goals[:, :2] - lay.targets[true, :2], axis=1) < 0.05
            wrong = [k for k in np.flatnonzero(place) if k != true]
            if not wrong:
                continue
            env._test_seed = seed
            info = _run_episode(env, lambda k, u, w=wrong[0]: w + 1 if k == 0 else 0)
            assert not info["correct"]
            assert info["conflict"], info["min_separation_m"]
            assert info["min_separation_m"] < u.task.safety_margin_m
            assert info["r_conflict"] == 0.0 or info["r_conflict"] == -1.0
            assert info["r_correct"] == -1.0
            hits += 1
            if hits == 2:
                break
        assert hits == 2
    finally:
        env.close()


def test_early_correct_handover_shortens_reach_and_lowers_pwl():
    env = gym.make("ReachEnvs/Handover-v0")
    try:
        for seed in range(4):
            env._test_seed = seed
            early = _run_episode(env, lambda k, u: u.oracle_action() if k == 0 else 0)
            late = _run_episode(env, lambda k, u: u.oracle_action() if k == u.n_frames - 2 else 0)
            assert early["correct"] and late["correct"]
            assert early["hand_path_m"] < late["hand_path_m"] - 0.05, seed
            assert early["pwl"] < late["pwl"], seed
            assert early["r_early"] > late["r_early"]
    finally:
        env.close()


def test_info_contract_and_sensor_frames():
    env = gym.make("ReachEnvs/Handover-v0", sensor="kinect30")
    u = env.unwrapped
    try:
        _, info = env.reset(seed=0)
        assert u.dt_s == pytest.approx(1.0 / get_sensor("kinect30").rate_hz)
        assert info["layout"] == "handover" and info["n_targets"] == 4
        np.testing.assert_array_equal(info["task_prior"], np.full(4, 0.25))  # no sequences
        assert info["start"] == 0
        f = info["sensor_frames"]
        assert (
            f["t"].shape == (1,) and f["hand"].shape == (1, 3) and f["joints"].shape == (1, 13, 3)
        )
        t_prev = f["t"][0]
        for _ in range(5):
            _, r, _, _, info = env.step(0)
            assert STEP_KEYS <= set(info)
            assert r == pytest.approx(sum(info["reward_terms"].values()))
            f = info["sensor_frames"]
            assert f["t"][0] - t_prev == pytest.approx(u.dt_s)
            t_prev = f["t"][0]
    finally:
        env.close()
    env = gym.make("ReachEnvs/Grid3x3-v0")
    try:
        _, info = env.reset(seed=0)
        p = info["task_prior"]
        assert p.shape == (9,) and p.sum() == pytest.approx(1.0)
    finally:
        env.close()


def test_dropouts_are_filled_in_the_observation():
    env = gym.make("ReachEnvs/Handover-v0")  # mediapipe30: frequent dropouts
    try:
        seen_gap = False
        for seed in range(6):
            obs, info = env.reset(seed=seed)
            done = False
            while not done:
                obs, _, te, tr, info = env.step(0)
                done = te or tr
                assert np.all(np.isfinite(obs["hand"]))
                h = info["sensor_frames"]["hand"]
                if h.shape[0] and not np.all(np.isfinite(h)):
                    seen_gap = True
                    assert obs["hand_valid"][-1] == 0.0
                    np.testing.assert_array_equal(obs["hand"][-1], obs["hand"][-2])
        assert seen_gap
    finally:
        env.close()


def test_after_the_reach_the_hand_window_holds_the_reach_s_last_frames():
    """Past the reach's last frame the env sends placeholders (``recorded`` False); they are no
    frames, so the window keeps the last W recorded ones and their validity flags."""
    env = gym.make("ReachEnvs/SortBins-v0", window=4)
    try:
        obs, info = env.reset(seed=0)
        n = env.unwrapped.n_frames
        recorded, past, done = [info["sensor_frames"]["hand"][0]], 0, False
        while not done:  # a commit at the reach's last frame: the robot moves on after it
            obs, _, te, tr, info = env.step(1 if len(recorded) == n - 1 else 0)
            done = te or tr
            if info["sensor_frames"]["recorded"][0]:
                recorded.append(info["sensor_frames"]["hand"][0])
                last = (obs["hand"].copy(), obs["hand_valid"].copy())
            else:
                past += 1
                np.testing.assert_array_equal(obs["hand"], last[0])
                np.testing.assert_array_equal(obs["hand_valid"], last[1])
        assert past > 0  # the robot was still moving after the reach
        tail = np.array(recorded[-4:], dtype=np.float32)
        ok = np.all(np.isfinite(tail), axis=1)
        np.testing.assert_array_equal(last[1], ok.astype(np.float32))
        np.testing.assert_array_equal(obs["hand"][ok], tail[ok])
    finally:
        env.close()


def test_close_twice_and_many_envs_alive():
    envs = [gym.make(i) for i in ("ReachEnvs/Handover-v0", "ReachEnvs/SortBins-v0")] * 2
    envs = [gym.make(e.spec.id) for e in envs]
    try:
        ids = {e.unwrapped.sim.client_id for e in envs}
        assert len(ids) == len(envs)
        for e in envs:
            e.reset(seed=0)
            e.step(1)
    finally:
        for e in envs:
            e.close()
            e.close()
    assert all(e.unwrapped.sim.closed for e in envs)


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec(mode):
    vec = gym.make_vec("ReachEnvs/Handover-v0", num_envs=2, vectorization_mode=mode)
    try:
        obs, infos = vec.reset(seed=0)
        assert obs["hand"].shape == (2, 10, 3)
        assert infos["task_prior"].shape == (2, 4)  # infos of the same structure stack
        for _ in range(3):
            obs, r, _, _, infos = vec.step(np.array([0, 1]))
        assert r.shape == (2,) and infos["hand_path_m"].shape == (2,)
        assert vec.spec.max_episode_steps == gym.spec("ReachEnvs/Handover-v0").max_episode_steps
    finally:
        vec.close()


def test_bad_arguments_raise_value_errors_naming_allowed_values():
    from reach_envs.env import ReachEnv

    with pytest.raises(ValueError, match="sort_bins"):
        ReachEnv("kitchen")
    with pytest.raises(ValueError, match="kinect30"):
        gym.make("ReachEnvs/Handover-v0", sensor="webcam")
    with pytest.raises(ValueError, match="recommit"):
        gym.make("ReachEnvs/Handover-v0", reward_weights={"speed": 1.0})
    data = synthesize("grid_2x2", n_per_class=1, subjects=1)
    with pytest.raises(ValueError, match=r"grid_2x2.*handover"):
        gym.make("ReachEnvs/Handover-v0", human_source=data)
    with pytest.raises(ValueError, match="rgb_array"), warnings.catch_warnings():
        warnings.simplefilter("ignore")  # gymnasium warns about the mode before we reject it
        gym.make("ReachEnvs/Handover-v0", render_mode="video")
    env = gym.make("ReachEnvs/Handover-v0")
    try:
        env.reset(seed=0)
        with pytest.raises(ValueError, match="wait"):
            env.step(99)
    finally:
        env.close()


def test_dataset_replay_follows_the_recorded_reach():
    data = synthesize("grid_2x2", n_per_class=2, subjects=1, sensor="vicon120", seed=1)
    env = gym.make("ReachEnvs/Grid2x2-v0", human_source=data, split="test")
    u = env.unwrapped
    try:
        _, info = env.reset(seed=0)
        hands = [info["sensor_frames"]["hand"]]
        done = False
        while not done:
            _, _, te, tr, info = env.step(0)
            hands.append(info["sensor_frames"]["hand"])
            done = te or tr
        replay = np.concatenate(hands)
        match = [tr for tr in u.dataset if tr.target == info["true_target"]]
        assert any(
            len(tr) == len(replay) and np.array_equal(tr.hand, replay, equal_nan=True)
            for tr in match
        )
    finally:
        env.close()


def test_rgb_render_shows_the_scene():
    env = gym.make("ReachEnvs/Handover-v0", render_mode="rgb_array", render_size=(160, 120))
    try:
        env.reset(seed=0)
        img = env.render()
        assert img.shape == (120, 160, 3) and img.dtype == np.uint8
        assert img.std() > 10  # not a blank frame
    finally:
        env.close()


def test_human_retarget_and_steer_keep_the_past_and_the_sensor_error():
    env = gym.make("ReachEnvs/Handover-v0")
    u = env.unwrapped
    try:
        env.reset(seed=2)
        for _ in range(6):
            env.step(0)
        human, k = u.human, u.frame
        past_hand = human.hand[: k + 1].copy()
        past_obs = human.observed_hand[: k + 1].copy()
        goal = u.layout.robot_goals[u.true_target, :3]
        human.retarget(k, goal, u.dt_s, not_before_s=0.8, width_m=0.14)
        assert human.retargeted
        np.testing.assert_array_equal(human.hand[: k + 1], past_hand)
        np.testing.assert_allclose(human.observed_hand[: k + 1], past_obs, atol=1e-12)
        np.testing.assert_allclose(human.hand[-1], goal, atol=1e-9)  # at rest at the goal
        assert np.linalg.norm(human.hand[-1] - human.hand[-2]) < 1e-3  # coming to rest
        assert human.t[-1] >= human.t[k] + 0.8 - 1e-9  # not before the gripper
        assert human.joints.shape == (human.n_frames, 13, 3)
        np.testing.assert_array_equal(human.joints[:, HAND_R], human.hand)
        human.steer(k, np.array([0.0, 0.0, 0.5]), u.dt_s)
        moved = np.broadcast_to(past_hand[k] + [0.0, 0.0, 0.5 * u.dt_s], human.hand[k + 1 :].shape)
        np.testing.assert_allclose(human.hand[k + 1 :], moved)
        np.testing.assert_array_equal(human.hand[: k + 1], past_hand)
    finally:
        env.close()
