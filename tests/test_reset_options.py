"""The env's public replay door, and the board's episodes through it.

A dataset ``human_source`` with its sensor view ``observed`` replays reach i on
``reset(options={"reach": i})`` (no randomness spent on the choice), ``options["task_prior"]``
is the prior of every step's info, and any other option is refused. The leaderboard's paired
episodes use only these options, and a uniform task prior is no prior to every predictor.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from human_models.data import ReachDataset
from human_models.sensors import apply_sensor, get_sensor
from human_models.synthesis import synthesize
from reach_envs.env import RESET_OPTIONS

ENV_ID = "ReachEnvs/Grid2x2-v0"


@pytest.fixture(scope="module")
def pair() -> tuple[ReachDataset, ReachDataset]:
    """Synthesized truths at 30 Hz and a kinect30 view of each (its noise and dropouts)."""
    truth = synthesize("grid_2x2", n_per_class=2, subjects=2, seed=3, rate_hz=30.0)
    preset = get_sensor("kinect30")
    rngs = [np.random.default_rng(i) for i in range(len(truth))]
    obs = [apply_sensor(tr, preset, r) for tr, r in zip(truth, rngs, strict=True)]
    return truth, ReachDataset(obs, truth.layout)


def _frames(env: Any, options: dict[str, Any], seed: int = 0) -> tuple[np.ndarray, list[dict]]:
    """(delivered hand frames of the recorded part, every info) of a waiting episode."""
    _, info = env.reset(seed=seed, options=options)
    infos = [info]
    while True:
        _, _, te, tr, info = env.step(0)
        infos.append(info)
        if te or tr:
            break
    sf = [i["sensor_frames"] for i in infos]
    hands = np.concatenate([f["hand"] for f in sf if f["recorded"][0]])
    return hands, infos


def test_reach_option_replays_that_reach_seen_through_observed(pair: Any) -> None:
    truth, obs = pair
    env = gym.make(ENV_ID, human_source=truth, observed=obs)
    u = env.unwrapped
    try:
        for i in (0, 5, len(truth) - 1):
            hands, infos = _frames(env, {"reach": i})
            assert infos[0]["true_target"] == truth[i].target
            n = min(len(truth[i]), len(obs[i]))
            np.testing.assert_array_equal(hands, np.asarray(obs[i].hand[:n]))
            assert not np.array_equal(hands, np.asarray(truth[i].hand[:n]))  # the noisy view
            np.testing.assert_allclose(u.human.hand_at(0), truth[i].hand[0], atol=1e-12)
    finally:
        env.close()


def test_choosing_the_reach_spends_no_randomness(pair: Any) -> None:
    """The env's generator after ``reset(seed=s, options={"reach": i})`` is the seeded one,
    whatever i: a chosen reach draws nothing that later draws would shift by."""
    truth, obs = pair
    env = gym.make(ENV_ID, human_source=truth, observed=obs)
    try:
        seeded = gym.utils.seeding.np_random(7)[0].bit_generator.state
        for i in (0, 3):
            env.reset(seed=7, options={"reach": i})
            assert env.unwrapped.np_random.bit_generator.state == seeded
        env.reset(seed=7)  # a drawn reach does draw
        assert env.unwrapped.np_random.bit_generator.state != seeded
    finally:
        env.close()


def test_task_prior_option_is_every_step_s_prior(pair: Any) -> None:
    truth, obs = pair
    env = gym.make(ENV_ID, human_source=truth, observed=obs)
    prior = np.array([0.4, 0.3, 0.2, 0.1])
    try:
        _, infos = _frames(env, {"reach": 1, "task_prior": prior})
        assert all(np.array_equal(i["task_prior"], prior) for i in infos)
        _, infos = _frames(env, {"reach": 1})
        assert all(np.array_equal(i["task_prior"], np.full(4, 0.25)) for i in infos)
    finally:
        env.close()


@pytest.mark.parametrize(
    ("options", "says"),
    [
        ({"trajectory": None}, r"unknown reset option.*'trajectory'.*'reach'"),
        ({"reach": 99}, r"one of the dataset's 8 reaches.*0\.\.7.*99"),
        ({"reach": True}, r"an int in 0\.\.7"),
        ({"reach": 0, "task_prior": [0.5, 0.5]}, r"shape \(4,\)"),
    ],
)
def test_bad_reset_options_are_refused_by_name(pair: Any, options: dict, says: str) -> None:
    truth, obs = pair
    env = gym.make(ENV_ID, human_source=truth, observed=obs)
    try:
        with pytest.raises(ValueError, match=says):
            env.reset(seed=0, options=options)
    finally:
        env.close()


def test_a_synthesizing_env_refuses_a_reach_index() -> None:
    env = gym.make(ENV_ID)
    try:
        with pytest.raises(ValueError, match="human_source='synth'"):
            env.reset(seed=0, options={"reach": 0})
    finally:
        env.close()


def test_observed_must_be_a_view_of_the_same_reaches(pair: Any) -> None:
    truth, obs = pair
    with pytest.raises(ValueError, match="observed has 3 reaches and human_source 8"):
        gym.make(ENV_ID, human_source=truth, observed=obs[:3])
    j = next(j for j in range(len(obs)) if obs[j].target != obs[0].target)
    order = [j, *(i for i in range(len(obs)) if i != j)]
    with pytest.raises(ValueError, match=r"observed reach 0 has target .* the reaches' order"):
        gym.make(ENV_ID, human_source=truth, observed=obs.subset(order))
    with pytest.raises(ValueError, match="pass that dataset as human_source"):
        gym.make(ENV_ID, observed=obs)
    with pytest.raises(ValueError, match="at 30 Hz and sensor 'vicon120' at 120 Hz"):
        gym.make(ENV_ID, human_source=truth, observed=obs, sensor="vicon120")
    with pytest.raises(ValueError, match="already split"):
        gym.make(ENV_ID, human_source=truth, observed=obs, split="test")


def test_board_episodes_use_only_the_public_options(monkeypatch: pytest.MonkeyPatch) -> None:
    """The paired episodes of a sequence task reach the env through `RESET_OPTIONS` only, and
    every episode's policy is reset with the info of its own reach and task prior."""
    from leaderboard.protocol import online
    from leaderboard.protocol.data import prepare_task
    from leaderboard.protocol.suites import QUICK

    task = dataclasses.replace(QUICK.task("grid_3x3_prior"), n_per_class=3)
    data = prepare_task(task, 0)
    seen: list[dict[str, Any]] = []
    make = online.make_env

    def spying(*args: Any) -> Any:
        env = make(*args)
        reset = env.reset

        def spy(**kw: Any) -> Any:
            assert set(kw["options"]) <= set(RESET_OPTIONS)
            obs, info = reset(**kw)
            seen.append({**kw["options"], "info": info})
            return obs, info

        env.reset = spy
        return env

    monkeypatch.setattr(online, "make_env", spying)
    online.paired_episodes(task, data, 0, None, lambda i: online._Never())
    plan = online.episode_plan(task, data, 0)
    assert [s["reach"] for s in seen[-len(plan.reaches) :]] == list(plan.reaches)
    assert data.priors is not None
    for s in seen:
        i, info = s["reach"], s["info"]
        assert info["true_target"] == data.test_truth[i].target
        np.testing.assert_array_equal(info["task_prior"], data.priors[i])


@pytest.mark.parametrize("name", ["pft", "inverse_planning", "nearest_direction"])
def test_a_uniform_prior_is_no_prior(name: str) -> None:
    """A predictor reset with a uniform task prior (the env's info outside sequence scenes)
    streams exactly what it streams with none."""
    from baselines.registry import make

    train = synthesize("grid_2x2", n_per_class=3, subjects=2, seed=1)
    test = synthesize("grid_2x2", n_per_class=1, subjects=1, seed=2)
    pred = make(name).fit(train)
    for uniform in (np.full(4, 0.25), np.full(4, 3.0)):
        for tr in test:
            assert np.array_equal(_stream(pred, tr, None), _stream(pred, tr, uniform))


def _stream(pred: Any, tr: Any, prior: np.ndarray | None) -> np.ndarray:
    """(T, K) beliefs of `pred` along reach `tr` of ``grid_2x2``, reset with `prior`."""
    from baselines.base import Frame
    from human_models.layouts import get_layout

    pred.reset(get_layout("grid_2x2"), prior=prior)
    frames = [Frame(t=float(t), hand=h) for t, h in zip(tr.t, tr.hand, strict=True)]
    return np.array([pred.update(f).probs for f in frames])
