"""The wrappers on a tiny fake env (no PyBullet), plus the real single- and multi-agent envs."""

from __future__ import annotations

from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from _toy import toy_dataset
from gymnasium import spaces
from pettingzoo.test import parallel_api_test

import reach_envs
from baselines.pft import PFT
from baselines.reference import NearestDirection
from baselines.wrappers import (
    ActionRepeat,
    BeliefRankActions,
    PredictorObservation,
    RobotBelief,
    ThresholdCommit,
    frames_from_info,
)
from human_models import get_layout


class FakeReachEnv(gym.Env):
    """Replays one toy reach, one sensor frame per step, following the reach-envs contract."""

    def __init__(self, layout: str = "grid_2x2", flatten: bool = False, dropout_every: int = 0):
        self.layout = get_layout(layout)
        self.data = toy_dataset(layout, n_per_class=2, seed=11)
        k = self.layout.n_targets
        self.action_space = spaces.Discrete(k + 1)
        inner = {
            "elapsed": spaces.Box(0.0, 1.0, (1,), np.float32),
            "hand": spaces.Box(-10, 10, (3,), np.float32),
        }
        self.flatten = flatten
        self.observation_space = (
            spaces.Box(-10, 10, (4,), np.float32) if flatten else spaces.Dict(inner)
        )
        self.dropout_every = dropout_every
        self.actions: list[int] = []

    def _frame(self):
        tr = self.traj
        h = tr.hand[self.k].copy()
        if self.dropout_every and self.k % self.dropout_every == 2:
            h[:] = np.nan
        return {"t": tr.t[self.k : self.k + 1] - tr.t[0], "hand": h[None]}

    def _obs(self):
        el = np.array([self.k / (len(self.traj) - 1)], np.float32)
        hand = np.nan_to_num(self.traj.hand[self.k]).astype(np.float32)
        return np.concatenate([el, hand]) if self.flatten else {"elapsed": el, "hand": hand}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.traj = self.data[int(self.np_random.integers(len(self.data)))]
        self.k = 0
        self.actions = []
        info = {
            "layout": self.layout.name,
            "start": self.traj.start,
            "task_prior": None,
            "n_targets": self.layout.n_targets,
            "sensor_frames": self._frame(),
        }
        return self._obs(), info

    def step(self, action):
        self.actions.append(int(action))
        commits = [a - 1 for a in self.actions if a > 0]
        self.k += 1
        done = self.k >= len(self.traj) - 1
        info = {
            "sensor_frames": self._frame(),
            "true_target": self.traj.target,
            "commitment": commits[-1] if commits else -1,
        }
        return self._obs(), 0.0, done, False, info


@pytest.fixture(scope="module")
def pft():
    return PFT().fit(toy_dataset("grid_2x2", n_per_class=4, seed=5))


@pytest.mark.parametrize("flatten", [False, True])
def test_observation_wrapper_adds_a_valid_belief(pft, flatten: bool) -> None:
    env = PredictorObservation(FakeReachEnv(flatten=flatten, dropout_every=5), pft)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    done = False
    while not done:
        obs, _, done, _, info = env.step(0)
        assert env.observation_space.contains(obs)
    p = obs["belief"] if not flatten else obs[4:8]
    assert p.sum() == pytest.approx(1, abs=1e-5)
    assert int(np.argmax(p)) == info["true_target"]
    top = obs["belief_top"][0] if not flatten else obs[8]
    assert top == pytest.approx(p.max())


def test_wrapper_matches_offline_stream(pft, tmp_path) -> None:
    """The wrapped belief equals feeding the reach's frames directly."""
    env = PredictorObservation(FakeReachEnv(), pft)
    obs, _ = env.reset(seed=3)
    traj = env.unwrapped.traj
    done = False
    while not done:
        obs, _, done, _, _ = env.step(0)
    direct = PFT.load(pft.save(tmp_path / "pft.npz"))
    direct.reset(get_layout("grid_2x2"), start=traj.start)
    from baselines.base import frames_of

    for f in frames_of(traj)[: env.unwrapped.k + 1]:
        b = direct.update(f)
    assert np.allclose(obs["belief"], b.probs, atol=1e-6)


def test_threshold_commit_commits_once_to_the_right_target(pft) -> None:
    env = FakeReachEnv()
    policy = ThresholdCommit(pft, threshold=0.6, min_fraction=0.3)
    for seed in range(4):
        obs, info = env.reset(seed=seed)
        policy.reset(info)
        done = False
        while not done:
            a = policy(obs, info)
            obs, _, done, _, info = env.step(a)
        commits = [(i, a) for i, a in enumerate(env.actions) if a != 0]
        assert len(commits) == 1
        step, a = commits[0]
        assert a - 1 == env.traj.target
        assert step / (len(env.traj) - 1) >= 0.3


def test_threshold_commit_reads_belief_from_wrapper() -> None:
    env = PredictorObservation(FakeReachEnv(), NearestDirection())
    policy = ThresholdCommit(None, threshold=0.9)
    obs, info = env.reset(seed=1)
    policy.reset(info)
    acts = []
    done = False
    while not done:
        acts.append(policy(obs, info))
        obs, _, done, _, info = env.step(acts[-1])
    assert sum(a != 0 for a in acts) <= 1


@pytest.mark.parametrize("ranks", [1, 2, 4])
def test_belief_rank_actions_commit_to_the_ranked_target(pft, ranks: int) -> None:
    """Action i sends the env the index (+1) of the belief's i-th most probable target at that
    step; 0 stays 0; the wrapped action space is Discrete(1 + ranks)."""
    inner = PredictorObservation(FakeReachEnv(), pft)
    env = BeliefRankActions(inner, ranks=ranks)
    assert env.action_space == spaces.Discrete(1 + ranks)
    obs, _ = env.reset(seed=2)
    rng = np.random.default_rng(0)
    done, sent, flags = False, [], []
    while not done:
        a = int(rng.integers(0, ranks + 1))
        assert np.allclose(obs["belief"], inner.belief.probs, atol=1e-6)
        order = np.argsort(-inner.belief.probs, kind="stable")  # the belief acted on
        sent.append((a, 0 if a == 0 else int(order[a - 1]) + 1))
        obs, _, done, _, info = env.step(a)
        # the flag: the commitment is the belief's top target
        on_top = info["commitment"] == int(np.argmax(inner.belief.probs))
        assert obs["committed_to_top"][0] == float(on_top)
        flags.append(on_top)
    assert [expected for _, expected in sent] == env.unwrapped.actions
    assert any(a > 0 for a, _ in sent) and any(a == 0 for a, _ in sent)
    assert any(flags) and env.observation_space.contains(obs)


def test_belief_rank_actions_bad_use(pft) -> None:
    with pytest.raises(ValueError, match="PredictorObservation"):
        BeliefRankActions(FakeReachEnv())
    with pytest.raises(ValueError, match="ranks"):
        BeliefRankActions(PredictorObservation(FakeReachEnv(), pft), ranks=5)
    env = BeliefRankActions(PredictorObservation(FakeReachEnv(), pft))
    env.reset(seed=0)
    with pytest.raises(ValueError, match="not in"):
        env.step(2)


def test_bad_arguments(pft) -> None:
    with pytest.raises(ValueError, match="threshold"):
        ThresholdCommit(pft, threshold=1.5)
    with pytest.raises(ValueError, match="min_frames"):
        ThresholdCommit(pft, min_frames=0)
    with pytest.raises(ValueError, match="recommit_margin"):
        ThresholdCommit(pft, recommit_margin=0.0)
    with pytest.raises(ValueError, match="min_fraction"):
        ThresholdCommit(pft, min_fraction=1.5)
    with pytest.raises(KeyError, match="belief"):
        ThresholdCommit(None)({"elapsed": np.zeros(1)}, {})
    assert frames_from_info({}) == []


def test_action_repeat_keeps_every_frame(pft) -> None:
    """Two env steps per action: the frames of both reach the belief, as without the repeat."""
    plain = PredictorObservation(FakeReachEnv(), pft)  # one predictor: one env at a time
    plain.reset(seed=3)
    for _ in range(6):
        plain.step(0)
    rep = PredictorObservation(ActionRepeat(FakeReachEnv(), 2), pft)
    rep.reset(seed=3)
    for _ in range(3):
        rep.step(0)
    assert np.allclose(rep.belief.probs, plain.belief.probs)
    assert rep.unwrapped.k == plain.unwrapped.k == 6
    with pytest.raises(ValueError, match="repeat"):
        ActionRepeat(FakeReachEnv(), 0)


def test_real_env() -> None:
    env = gym.make("ReachEnvs/Grid2x2-v0")
    try:
        layout = env.unwrapped.layout
        pred = NearestDirection()
        wrapped = PredictorObservation(env, pred)
        spec = wrapped.spec
        assert spec is not None
        assert spec.additional_wrappers[-1].name == "PredictorObservation"
        assert isinstance(spec.additional_wrappers[-1].kwargs["predictor"], NearestDirection)
        obs, info = wrapped.reset(seed=0)
        policy = ThresholdCommit(None, threshold=0.7)
        policy.reset(info)
        for _ in range(400):
            obs, _, term, trunc, info = wrapped.step(policy(obs, info))
            assert obs["belief"].shape == (layout.n_targets,)
            if term or trunc:
                break
    finally:
        env.close()


def test_robot_belief_wrapper_on_the_real_parallel_env() -> None:
    """`RobotBelief` passes PettingZoo's parallel API test on the handover scene; the robot's
    observation ends with the belief, its top probability and entropy; action 1 commits to the
    belief's top target (the env's commitment is its argmax); a non-reach-envs env is refused."""

    def make() -> RobotBelief:
        return RobotBelief(reach_envs.parallel_env(scene="handover"), NearestDirection())

    parallel_api_test(make(), num_cycles=40)
    env = make()
    k = env.layout.n_targets
    assert env.action_space("robot") == spaces.Discrete(2)
    obs, _ = env.reset(seed=4)
    assert env.observation_space("robot").contains(obs["robot"])
    zero = np.zeros(env.action_space("human").shape, np.float32)
    for _ in range(12):
        obs, *_ = env.step({"human": zero, "robot": 0})
    belief = obs["robot"][-(k + 2) : -2]
    assert belief.sum() == pytest.approx(1.0, abs=1e-5) and belief.max() == obs["robot"][-2]
    top = int(np.argmax(env.probs))
    _, _, _, _, infos = env.step({"human": zero, "robot": 1})
    assert infos["robot"]["commitment"] == top
    with pytest.raises(ValueError, match="not in"):
        env.step({"human": zero, "robot": 3})
    env.close()
    with pytest.raises(ValueError, match="reach-envs parallel env"):
        RobotBelief(SimpleNamespace(possible_agents=["human", "robot"]), NearestDirection())


def test_predictors_are_fed_the_recorded_frames_only() -> None:
    # after the reach's end the env sends placeholder frames (NaN, recorded False) to keep the
    # info's shapes; they are not frames a predictor should see
    env = gym.make("ReachEnvs/Handover-v0")
    try:
        _, info = env.reset(seed=3)
        n = env.unwrapped.n_frames
        fed, steps, done = len(frames_from_info(info)), 1, False
        while not done:  # a commit at the reach's last frame: the robot moves on after it
            _, _, term, trunc, info = env.step(1 if steps == n - 1 else 0)
            fed += len(frames_from_info(info))
            steps += 1
            done = term or trunc
        assert steps > n  # the episode ran past the reach's end
        assert fed == n
    finally:
        env.close()
