"""What users of Gymnasium, panda-gym and Minari expect of the envs: a spec with a time limit
that never cuts an episode and a reward threshold, the same info structure at reset and every
step, a headless ``check_env`` that cannot kill the process, and no PyBullet banner.

Checks that could end the Python process (PyBullet's GUI) or that read the process's output run
in a subprocess.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import reach_envs
from human_models import reach_bounds as bounds
from human_models.layouts import SCENES, get_layout
from human_models.population import Population
from human_models.synthesis import SubjectProfile, make_subjects, sample_reach
from reach_envs import registration as reg
from reach_envs.source import SUBJECT_SEED

IDS = reach_envs.ENV_IDS


def _run_python(code: str, display: bool = False) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120
    )


def _signature(value: Any) -> Any:
    """The structure Minari needs to be equal at every step: keys, types, shapes, dtypes."""
    if isinstance(value, dict):
        return {k: _signature(v) for k, v in sorted(value.items())}
    if isinstance(value, np.ndarray):
        return ("ndarray", value.shape, str(value.dtype))
    return type(value).__name__


def _late_wrong_commit(env: gym.Env) -> list[dict[str, Any]]:
    """An episode whose robot is still moving after the reach (a wrong commit at the last
    frame that takes actions): every info, the reset's first."""
    u = env.unwrapped
    _, info = env.reset(seed=1)
    infos, done, k = [info], False, 0
    wrong = (u.true_target + 1) % u.layout.n_targets + 1
    while not done:
        _, _, te, tr, info = env.step(wrong if k == u.n_frames - 2 else 0)
        infos.append(info)
        k, done = k + 1, te or tr
    return infos


def test_specs_have_a_time_limit_and_a_reward_threshold():
    for s in SCENES:
        spec = gym.spec(s.env_id)
        assert spec.max_episode_steps == reg.episode_step_bound(s.layout) > 0
        assert spec.reward_threshold == pytest.approx(0.8 * (1.0 + 0.5))
        assert spec.kwargs == {"layout": s.layout}


@pytest.mark.parametrize("scene", SCENES, ids=lambda s: s.layout)
def test_the_bound_covers_the_slowest_reaches_the_scene_synthesizes(scene):
    """Independent check of `longest_reach_s`: reaches of the slowest person the bound allows,
    standing farthest off and turned most, from every start to every target, never last
    longer; the env's subject pool is faster than that person."""
    lay = get_layout(scene.layout)
    bound = bounds.longest_reach_s(lay)
    pop = Population()
    slowest = bounds.SLOWEST_SPEED_FACTOR
    assert slowest == pytest.approx(math.exp(4 * 0.15))
    cap = pop.base_offset_max_m
    longest = 0.0
    rng = np.random.default_rng(0)
    for turn in (-bounds.TURN_MAX_RAD, bounds.TURN_MAX_RAD):
        person = SubjectProfile(
            "slow", speed_factor=slowest, base_offset_m=(-cap, cap), turn_rad=turn
        )
        for k in range(0, lay.n_targets, max(1, lay.n_targets // 12)):
            for s in range(lay.n_starts):
                for _ in range(3):
                    tr = sample_reach(lay, rng, target=k, start=s, subject=person, rate_hz=120.0)
                    longest = max(longest, float(tr.t[-1]))
    assert longest <= bound
    assert bound < 2.5 * longest  # a bound, not a blank cheque
    pool = make_subjects(8, np.random.default_rng(SUBJECT_SEED), hand_side=lay.hand_side)
    assert max(p.speed_factor for p in pool) < slowest


@pytest.mark.parametrize("env_id", IDS)
def test_no_episode_outlasts_max_episode_steps_and_the_env_ends_it(env_id):
    env = gym.make(env_id)
    u, limit = env.unwrapped, env.spec.max_episode_steps
    try:
        for seed, policy in ((0, "wait"), (1, "oracle"), (2, "late"), (3, "recommit")):
            env.reset(seed=seed)
            k, done = 0, False
            while not done:
                late = k == u.n_frames - 2
                a = {
                    "oracle": u.oracle_action() if k == 0 else 0,
                    "wait": 0,
                    "late": u.oracle_action() % u.layout.n_targets + 1 if late else 0,
                    "recommit": (k // 3) % env.action_space.n,
                }[policy]
                _, _, te, tr, _ = env.step(a)
                k, done = k + 1, te or tr
            assert k < limit, (policy, k, limit)  # so TimeLimit never fired
            natural_end = u.frame >= u.n_frames - 1 or u.frame * u.dt_s >= u._time_limit_s - 1e-9
            assert natural_end
    finally:
        env.close()


def test_a_dataset_envs_step_bound_covers_its_episodes():
    from human_models.synthesis import synthesize

    data = synthesize("grid_2x2", n_per_class=1, subjects=2, sensor="vicon120", seed=2)
    env = gym.make("ReachEnvs/Grid2x2-v0", human_source=data)
    u = env.unwrapped
    try:
        longest = 0
        for seed in range(6):
            env.reset(seed=seed)
            k, done = 0, False
            while not done:
                _, _, te, tr, _ = env.step(u.oracle_action() % 4 + 1 if k == u.n_frames - 2 else 0)
                k, done = k + 1, te or tr
            longest = max(longest, k)
        assert longest <= u.step_bound <= env.spec.max_episode_steps
    finally:
        env.close()


def test_truncation_step_is_the_one_the_bound_counts():
    """With a short hold and a commit at the last frame, the env truncates at the first step k
    with k·dt >= reach + hold (the count `episode_step_bound` sums)."""
    env = gym.make("ReachEnvs/SortBins-v0", max_hold_s=0.05)
    u = env.unwrapped
    try:
        env.reset(seed=0)
        k, te, tr = 0, False, False
        while not (te or tr):
            _, _, te, tr, _ = env.step(u.oracle_action() if k == u.n_frames - 2 else 0)
            k += 1
        assert tr and not te
        assert k == math.ceil((u._reach_end_s + 0.05) / u.dt_s - 1e-9)
        assert k == reg.steps_of(u._reach_end_s, 0.05, u.rate_hz)
    finally:
        env.close()


def test_an_env_whose_episodes_outlast_the_time_limit_warns_naming_the_fix():
    with pytest.warns(reg.EpisodeLimitWarning, match=r"pass max_episode_steps=(\d+)") as rec:
        env = gym.make("ReachEnvs/Handover-v0", max_hold_s=60.0)
    env.close()
    u = env.unwrapped
    assert f"max_episode_steps={u.step_bound} " in str(rec[0].message)
    assert u.step_bound == reg.episode_step_bound("handover", 60.0, u.rate_hz)
    assert u.step_bound > env.spec.max_episode_steps
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the fastest sensor is what the registered bound counts
        fast = gym.make("ReachEnvs/Handover-v0", sensor="vicon120")
    fast.close()
    assert fast.unwrapped.step_bound == fast.spec.max_episode_steps


@pytest.mark.parametrize("env_id", IDS)
def test_info_has_the_same_keys_types_and_shapes_at_reset_and_every_step(env_id):
    env = gym.make(env_id)
    try:
        infos = _late_wrong_commit(env)
    finally:
        env.close()
    first = _signature(infos[0])
    assert {"hand_path_m", "layout", "n_targets", "task_prior", "sensor_frames"} <= set(first)
    assert all(_signature(i) == first for i in infos[1:])
    assert len(infos) > env.unwrapped.n_frames  # steps after the reach's end were checked
    last = infos[-1]["sensor_frames"]
    assert np.isnan(last["hand"]).all() and last["t"][0] > infos[-2]["sensor_frames"]["t"][0]
    stacked = np.stack([i["sensor_frames"]["hand"] for i in infos])  # what a dataset stores
    assert stacked.shape == (len(infos), 1, 3)
    prior = infos[0]["task_prior"]
    assert prior.shape == (get_layout(reg.ENV_LAYOUTS[env_id]).n_targets,)
    assert prior.sum() == pytest.approx(1.0)


def test_pettingzoo_infos_have_the_same_structure_at_reset_and_step():
    env = reach_envs.parallel_env("assembly", human="velocity")
    try:
        _, infos = env.reset(seed=0)
        first = {a: _signature(i) for a, i in infos.items()}
        while env.agents:
            actions = {"human": np.zeros(3, np.float32), "robot": 0}
            _, _, _, _, infos = env.step(actions)
            assert {a: _signature(i) for a, i in infos.items()} == first
    finally:
        env.close()


def test_human_render_mode_without_display_raises_and_check_env_passes_headless():
    code = """
import warnings
import gymnasium as gym
import reach_envs
from gymnasium.utils.env_checker import check_env
try:
    gym.make("ReachEnvs/Handover-v0", render_mode="human")
except ValueError as exc:
    print("raised:", exc)
from reach_envs.sim import PyBulletSim
try:
    PyBulletSim(gui=True)
except ValueError as exc:
    print("sim raised:", exc)
env = gym.make("ReachEnvs/Handover-v0")
print("modes:", env.unwrapped.metadata["render_modes"])
with warnings.catch_warnings():
    warnings.simplefilter("error")
    check_env(env.unwrapped)
env.close()
print("check_env passed")
"""
    out = _run_python(code)
    assert out.returncode == 0, out.stderr
    assert "raised: render_mode='human'" in out.stdout
    assert "rgb_array" in out.stdout and "set DISPLAY" in out.stdout
    assert "modes: ['rgb_array']" in out.stdout
    assert "sim raised: the PyBullet GUI needs a display" in out.stdout
    assert "check_env passed" in out.stdout


def test_making_and_stepping_envs_prints_no_pybullet_banner():
    code = """
import gymnasium as gym
import reach_envs
for env_id in ("ReachEnvs/Handover-v0", "ReachEnvs/SortBins-v0"):
    env = gym.make(env_id)
    env.reset(seed=0)
    env.step(1)
    env.close()
print("done")
"""
    out = _run_python(code)
    assert out.returncode == 0, out.stderr
    assert out.stdout.splitlines() == ["done"]
    assert "pybullet build time" not in out.stderr
