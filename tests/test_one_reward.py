"""The env's reward and the tuning replay's are one: a commit rule driven through the real env of
every scene and the same rule replayed on the same belief trace (`baselines.commit_rules`) get
the same return, term by term.

The terms a replay knows (``correct``, ``early``, ``recommit`` and the mental workload of the
commits inside ``ergo``) must agree to 1e-9; what only the physics knows is separated out by
name: ``conflict``, and ``ergo_physics`` (the physical workload, waiting and near misses inside
``ergo``), which the shared `reach_envs.task.end_terms` must explain from the env's measurements.
In the closed-loop handover a correct commit re-targets the hand and the env takes no further
commit; the replay stops at the same frame by the same rule (`reach_envs.task.closed_loop_stop`,
through `baselines.commit_rules.handover_stop`, as `leaderboard.protocol.tuning` replays it), which
`test_the_handover_replay_stops_where_the_env_does` checks on a correct first commit that a
replay without the stop would follow with a re-commit,
`test_handover_replay_terms_equal_the_env_terms_for_every_rule` on random reaches under every
rule, and `test_a_correct_commit_after_the_hand_passed_the_handover_point_does_not_stop` on a
late correct commit, which re-targets nothing.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

from baselines.base import Belief
from baselines.commit_rules import CommitRule, Replay, Stop, replay, replay_terms
from baselines.wrappers import ThresholdCommit
from human_models.data import ReachDataset
from human_models.layouts import SCENES, get_layout, scene_rules
from leaderboard.protocol.tuning import val_stops
from reach_envs.registration import ENV_IDS
from reach_envs.task import (
    DEFAULT_REWARD_WEIGHTS,
    NO_PHYSICS,
    REWARD_TERMS,
    CommitRecord,
    Workload,
    closed_loop_stop,
    commit_step,
    end_terms,
)

W = DEFAULT_REWARD_WEIGHTS
#: the terms a replay of commits knows, compared to this tolerance
REPLAYED = ("correct", "early", "recommit")
TOL = 1e-9
#: random episodes per scene (about 0.05 s each with the default settings)
EPISODES = 10
#: random Handover reaches, each played under every rule of RULES
HANDOVER_REACHES = 12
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


def _replayer(env_id: str, reaches: list[tuple]) -> Any:
    """The env `env_id` replaying `reaches` (``(truth, observed)`` pairs) as the tuning's
    episodes do: reach i on ``reset(options={"reach": i})``."""
    layout = get_layout(next(s.layout for s in SCENES if s.env_id == env_id))
    truth = ReachDataset([r[0] for r in reaches], layout)
    return gym.make(
        env_id, human_source=truth, observed=ReachDataset([r[1] for r in reaches], layout)
    )


def _run(env: Any, rule: CommitRule, probs: np.ndarray, reach: int, seed: int) -> dict[str, Any]:
    """One episode of `rule` on the trace `probs` through the real env (`_replayer`), replaying
    its reach `reach`: the summed terms, the return, the accepted commits ``(frame, target)``,
    the frame after which the hand re-targeted (None: it did not) and the final info."""
    u = env.unwrapped
    policy = ThresholdCommit.from_rule(_Trace(probs), rule)
    o, info = env.reset(seed=seed, options={"reach": reach})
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


def _random_episodes(env_id: str, seed: int, count: int) -> tuple[Any, list[tuple], list]:
    """`count` reaches that `env_id` synthesizes from `seed`, a belief trace for each
    (`_beliefs`, mode ``e % 3``) and the env replaying them (`_replayer`)."""
    synth = gym.make(env_id).unwrapped
    rng = np.random.default_rng(seed)
    reaches, traces = [], []
    for e in range(count):
        reaches.append(synth.source.sample(rng)[:2])
        k, n = synth.layout.n_targets, synth.step_bound + 2
        traces.append(_beliefs(rng, k, n, reaches[-1], e % 3))
    synth.close()
    return _replayer(env_id, reaches), reaches, traces


def _handover_reach() -> tuple[Any, tuple]:
    """The Handover env replaying one reach drawn with seed 0, and that reach."""
    synth = gym.make("ReachEnvs/Handover-v0").unwrapped
    reach = synth.source.sample(np.random.default_rng(0))[:2]
    synth.close()
    return _replayer("ReachEnvs/Handover-v0", [reach]), reach


def _record(rep: Replay, target: int, t: np.ndarray) -> CommitRecord:
    rec = CommitRecord()
    for j, k in rep.commits:
        rec = commit_step(rec, k, float(t[j] - t[0]), target)
    return rec


def _stop(layout: Any, reach: tuple) -> Stop | None:
    """The replay's stop on `reach` as the tuning builds it (None: an open-loop scene)."""
    stops = _val_stops(layout, reach)
    return None if stops is None else stops[0]


def _val_stops(layout: Any, reach: tuple) -> list[Stop] | None:
    """`val_stops` of a seed whose only validation reach is ``(truth, observed)`` in `layout`."""
    truth, obs = reach
    val = SimpleNamespace(val_truth=ReachDataset([truth], layout), val=ReachDataset([obs], layout))
    return val_stops(val)


def _compare(
    env: Any, ep: dict[str, Any], rule: CommitRule, probs: np.ndarray, reach: tuple
) -> dict[str, float]:
    """Assert that the replay's terms equal the env's; the physics terms by name."""
    truth, obs = reach
    info, target, n = ep["info"], int(obs.target), min(len(truth), len(obs))
    t = np.asarray(obs.t[:n], dtype=np.float64)
    rep = replay(rule, probs[:n], stop=_stop(env.unwrapped.layout, reach))
    assert list(rep.commits) == ep["commits"], "the replay's commits are not the env's"
    if ep["stop"] is not None:  # the env stopped after a correct commit at that frame
        assert rep.final == target and rep.final_frame is not None
        assert rep.final_frame <= ep["stop"]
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
    env, reaches, traces = _random_episodes(env_id, ENV_IDS.index(env_id), EPISODES)
    u = env.unwrapped
    seen = {"recommit": 0, "wrong": 0, "correct": 0, "none": 0, "stopped": 0}
    try:
        for e, ((truth, obs), probs) in enumerate(zip(reaches, traces, strict=True)):
            rule = RULES[e % len(RULES)]
            ep = _run(env, rule, probs, e, e)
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


def test_the_handover_replay_stops_where_the_env_does() -> None:
    """A correct commit at the first frame re-targets the hand to the gripper and the env takes
    no further commit; the tuning's replay stops there too, where a replay of the whole reach
    re-commits to the target the beliefs turn to."""
    env, (truth, obs) = _handover_reach()
    try:
        k, target = env.unwrapped.layout.n_targets, int(truth.target)
        probs = np.full((env.unwrapped.step_bound + 2, k), 0.1 / (k - 1))
        probs[:, (target + 1) % k] = 0.9
        probs[:3] = np.roll(probs[:3], target - (target + 1) % k, axis=1)
        rule = CommitRule(0.5, 1, 0.5)
        ep = _run(env, rule, probs, 0, 0)
        assert ep["stop"] == 0 and ep["commits"] == [(0, target)]
        n = min(len(truth), len(obs))
        stop = _stop(env.unwrapped.layout, (truth, obs))
        assert list(replay(rule, probs[:n], stop=stop).commits) == ep["commits"]
        assert len(replay(rule, probs[:n]).commits) == 2  # without the stop: a re-commit
        _compare(env, ep, rule, probs, (truth, obs))
    finally:
        env.close()


def test_handover_replay_terms_equal_the_env_terms_for_every_rule() -> None:
    """On random Handover reaches and beliefs, every rule's replay (cut by the shared stop)
    pays what the env pays, term by term; some episodes stop, some of them after a correct
    commit that the beliefs later leave."""
    env, reaches, traces = _random_episodes("ReachEnvs/Handover-v0", 2024, HANDOVER_REACHES)
    stopped = cut = 0
    try:
        for e, ((truth, obs), probs) in enumerate(zip(reaches, traces, strict=True)):
            n = min(len(truth), len(obs))
            for i, rule in enumerate(RULES):
                ep = _run(env, rule, probs, e, 100 * e + i)
                _compare(env, ep, rule, probs, (truth, obs))
                stopped += ep["stop"] is not None
                cut += len(replay(rule, probs[:n]).commits) > len(ep["commits"])
    finally:
        env.close()
    assert stopped and cut, (stopped, cut)


def test_the_tuning_stops_only_closed_loop_scenes() -> None:
    """`val_stops` gives a stop per validation reach in the closed-loop scenes only, so the
    other scenes' replays (and their boards) are the plain ones."""
    env, (truth, obs) = _handover_reach()
    env.close()
    for spec in SCENES:
        layout = get_layout(spec.layout)
        closed = scene_rules(layout).closed_loop_handover
        reach = (truth.replace(target=0), obs.replace(target=0))  # a target of every layout
        assert (_val_stops(layout, reach) is not None) == closed, spec.layout


def test_a_correct_commit_after_the_hand_passed_the_handover_point_does_not_stop() -> None:
    """Once the hand has passed the handover point it reaches all the way: a correct commit then
    re-targets nothing, and the env and the replay both take the re-commit that follows."""
    env, (truth, obs) = _handover_reach()
    u = env.unwrapped
    try:
        k, target, n = u.layout.n_targets, int(truth.target), min(len(truth), len(obs))
        hand = np.asarray(truth.hand[:n])
        late = [j for j in range(n - 4) if not closed_loop_stop(u.layout, hand, j, target, target)]
        j = late[0]  # the first frame after which a correct commit does not stop
        probs = np.full((u.step_bound + 2, k), 1.0 / k)
        probs[j : j + 2] = np.eye(k)[target] * 0.9 + 0.1 / k
        probs[j + 2 :] = np.eye(k)[(target + 1) % k] * 0.9 + 0.1 / k
        rule = CommitRule(0.5, 1, 0.5)
        ep = _run(env, rule, probs, 0, 0)
        assert ep["stop"] is None and ep["commits"] == [(j, target), (j + 2, (target + 1) % k)]
        _compare(env, ep, rule, probs, (truth, obs))
    finally:
        env.close()
