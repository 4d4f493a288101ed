"""The env's reward and the tuning replay's are one: a commit rule driven through the real env of
every scene and the same rule replayed on the same belief trace (`baselines.commit_rules`) get
the same return, term by term.

The terms a replay knows (``correct``, ``early``, ``recommit`` and the mental workload of the
commits inside ``ergo``) must agree to 1e-9; what only the physics knows is separated out by
name: ``conflict``, and ``ergo_physics`` (the physical workload, waiting and near misses inside
``ergo``), which the shared `reach_envs.task.end_terms` must explain from the env's measurements.
In the closed-loop handover a correct commit re-targets the hand and the env takes no further
commit (``closed_loop_stop``): the replay is cut at that frame, and
`test_the_default_replay_ignores_the_handover_stop` records that the tuning's replay does not.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from baselines.base import Belief
from baselines.commit_rules import CommitRule, Replay, replay, replay_terms
from baselines.wrappers import ThresholdCommit
from human_models.layouts import SCENES, scene_rules
from reach_envs.registration import ENV_IDS
from reach_envs.task import (
    DEFAULT_REWARD_WEIGHTS,
    NO_PHYSICS,
    REWARD_TERMS,
    CommitRecord,
    Workload,
    commit_step,
    end_terms,
)

W = DEFAULT_REWARD_WEIGHTS
#: the terms a replay of commits knows, compared to this tolerance
REPLAYED = ("correct", "early", "recommit")
TOL = 1e-9
#: random episodes per scene (about 0.05 s each with the default settings)
EPISODES = 10
#: commit-once and re-commit rules, immediate and cautious
RULES = (
    CommitRule(0.0),
    CommitRule(0.5, 3),
    CommitRule(0.9),
    CommitRule(0.0, 1, 0.1),
    CommitRule(0.4, 2, 0.25),
    CommitRule(0.6, 4, 0.5),
)


class _Trace:
    """A predictor that serves a fixed belief trace, row j after the j-th frame."""

    uses_label = False

    def __init__(self, probs: np.ndarray) -> None:
        self.probs = probs
        self.j = 0

    def reset(self, layout: Any, *, start: int | None = None, prior: Any = None) -> None:
        self.j = 0

    def update(self, frame: Any) -> Belief:
        self.j += 1
        return Belief(self.probs[self.j - 1])


def _beliefs(rng: np.random.Generator, k: int, n: int, reach: tuple, mode: int) -> np.ndarray:
    """(n, k) beliefs: noise (mode 0), or drifting over the reach to its true target (1) or to
    a wrong one (2)."""
    p = rng.dirichlet(np.full(k, 0.3), size=n)
    if mode:
        target = int(reach[0].target)
        lean = target if mode == 1 else (target + 1 + int(rng.integers(k - 1))) % k
        ramp = np.minimum(np.arange(n) / len(reach[0]), 1.0)
        p[:, lean] += rng.uniform(1.0, 4.0) * ramp
        p /= p.sum(axis=1, keepdims=True)
    return p


def _run(env: Any, rule: CommitRule, probs: np.ndarray, reach: tuple, seed: int) -> dict[str, Any]:
    """One episode of `rule` on the trace `probs` through the real env, replaying the reach
    ``(truth, observed)`` as the tuning's episodes do: the summed terms, the return, the
    accepted commits ``(frame, target)``, the frame after which the hand re-targeted (None:
    it did not) and the final info."""
    u = env.unwrapped
    policy = ThresholdCommit.from_rule(_Trace(probs), rule)
    truth, obs = reach
    o, info = env.reset(seed=seed, options={"trajectory": truth, "observed": obs})
    policy.reset(info)
    terms, total, commits, stop, done = dict.fromkeys(REWARD_TERMS, 0.0), 0.0, [], None, False
    while not done:
        k, before = u.frame, info["commitment"]
        o, r, te, tr, info = env.step(policy(o, info))
        total += float(r)
        for name in REWARD_TERMS:
            terms[name] += info["reward_terms"][name]
        if info["commitment"] != before:
            commits.append((k, int(info["commitment"])))
        if stop is None and u.human.retargeted:
            stop = k
        done = te or tr
    return {"terms": terms, "return": total, "commits": commits, "stop": stop, "info": info}


def _record(rep: Replay, target: int, t: np.ndarray) -> CommitRecord:
    rec = CommitRecord()
    for j, k in rep.commits:
        rec = commit_step(rec, k, float(t[j] - t[0]), target)
    return rec


def _compare(
    env: Any, ep: dict[str, Any], rule: CommitRule, probs: np.ndarray, reach: tuple
) -> dict[str, float]:
    """Assert that the replay's terms equal the env's; the physics terms by name."""
    truth, obs = reach
    info, target, n = ep["info"], int(obs.target), min(len(truth), len(obs))
    t = np.asarray(obs.t[:n], dtype=np.float64)
    rep = replay(rule, probs[:n], last_frame=ep["stop"])  # closed_loop_stop
    assert list(rep.commits) == ep["commits"], "the replay's commits are not the env's"
    mine, env_terms = replay_terms(rep, target, t, W), ep["terms"]
    for name in REPLAYED:
        assert env_terms[name] == pytest.approx(mine[name], abs=TOL), name
    assert mine["conflict"] == 0.0
    assert env_terms["conflict"] == (-W["conflict"] if info["conflict"] else 0.0)
    # ergo: the replay's part (the mental workload of the env's commits) and the physics' part
    st, reach_end_s = env.unwrapped.task.state, float(t[-1] - t[0])
    assert _record(rep, target, t) == st.record
    free = end_terms(st.record, target, reach_end_s, W, NO_PHYSICS)
    assert mine["ergo"] == pytest.approx(free.ergo, abs=TOL), "ergo"
    duration_s = env.unwrapped.frame * env.unwrapped.dt_s  # the env's (`ReachEnv._episode_end`)
    measured = Workload(info["pwl"], st.wait_s, info["near_misses"], duration_s)
    full = end_terms(st.record, target, reach_end_s, W, measured)
    assert env_terms["ergo"] == pytest.approx(full.ergo, abs=TOL), "ergo_physics"
    assert info["mwl"] == pytest.approx(full.mwl, abs=TOL)
    if st.wait_s == 0 and info["near_misses"] == 0:  # then the physics adds the PWL only
        assert info["mwl"] == pytest.approx(free.mwl, abs=TOL)
    physics = {"conflict": env_terms["conflict"], "ergo_physics": env_terms["ergo"] - free.ergo}
    replayed = sum(mine[name] for name in (*REPLAYED, "ergo"))
    assert ep["return"] == pytest.approx(replayed + sum(physics.values()), abs=TOL)
    return physics


def test_the_ids_are_the_scene_table() -> None:
    assert ENV_IDS == tuple(s.env_id for s in SCENES)


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_replay_return_equals_the_env_return_term_by_term(env_id: str) -> None:
    env = gym.make(env_id)
    u = env.unwrapped
    rng = np.random.default_rng(ENV_IDS.index(env_id))
    seen = {"recommit": 0, "wrong": 0, "correct": 0, "none": 0, "stopped": 0}
    try:
        for e in range(EPISODES):
            truth, obs, _ = u.source.sample(rng)
            rule = RULES[e % len(RULES)]
            probs = _beliefs(rng, u.layout.n_targets, u.step_bound + 2, (truth, obs), e % 3)
            ep = _run(env, rule, probs, (truth, obs), e)
            physics = _compare(env, ep, rule, probs, (truth, obs))
            assert physics["ergo_physics"] < 0  # the PWL (>= 0.125) and any wait or near miss
            final = ep["info"]["commitment"]
            seen["recommit"] += len(ep["commits"]) > 1
            seen["none"] += final < 0
            seen["correct"] += final == truth.target
            seen["wrong"] += 0 <= final != truth.target
            seen["stopped"] += ep["stop"] is not None
    finally:
        env.close()
    assert seen["recommit"] and seen["correct"] and (seen["wrong"] or seen["none"]), seen
    assert bool(seen["stopped"]) == scene_rules(u.layout).closed_loop_handover, seen


@pytest.mark.xfail(strict=True, reason="the tuning's replay does not know the handover's stop")
def test_the_default_replay_ignores_the_handover_stop() -> None:
    """A correct commit at the first frame re-targets the hand to the gripper and the env takes
    no further commit; the replay of the whole reach (what `leaderboard.protocol.tuning` scores)
    still
    re-commits to the target the beliefs turn to."""
    env = gym.make("ReachEnvs/Handover-v0")
    try:
        truth, obs, _ = env.unwrapped.source.sample(np.random.default_rng(0))
        k, target = env.unwrapped.layout.n_targets, int(truth.target)
        probs = np.full((env.unwrapped.step_bound + 2, k), 0.1 / (k - 1))
        probs[:, (target + 1) % k] = 0.9
        probs[:3] = np.roll(probs[:3], target - (target + 1) % k, axis=1)
        rule = CommitRule(0.5, 1, 0.5)
        ep = _run(env, rule, probs, (truth, obs), 0)
        assert ep["stop"] == 0 and ep["commits"] == [(0, target)]
        n = min(len(truth), len(obs))
        assert list(replay(rule, probs[:n]).commits) == ep["commits"]
    finally:
        env.close()
