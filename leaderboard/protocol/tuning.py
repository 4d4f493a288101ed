"""Tune a predictor's commit rule on its validation reaches, never on a test reach.

The validation reaches are held out of the training part (`leaderboard.protocol.data.split_task`):
the predictor is fitted on the rest and streams them like test reaches, so it is no more sure
of them than of a new reach. Tuning replays the streamed beliefs under every rule of
`baselines.commit_rules.rule_grid` (cheap: no physics) and ranks the rules by the env's
reward terms that need no physics (`baselines.commit_rules.proxy_return`, which pays with the
env's own functions, `reach_envs.task.episode_terms`; in a closed-loop handover scene the
replay stops where the env does, `baselines.commit_rules.handover_stop`, read off the true
validation reach); the best ``confirm_candidates`` then
run in the task's env on validation episodes, and the one with the highest mean return is the
tuned rule (ties: the better replay score).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from baselines.commit_rules import (
    CommitRule,
    Stop,
    handover_stop,
    proxy_return,
    replay,
    rule_grid,
)
from human_models.data import ReachDataset
from human_models.layouts import scene_rules
from leaderboard.protocol.data import TaskData
from leaderboard.protocol.online import ReplayOrLive, make_env, run_plan, val_plan
from leaderboard.protocol.suites import Task


@dataclass(frozen=True)
class TunedRule:
    """The tuned commit rule of one seed.

    Attributes:
        rule: the rule.
        replay_return: its mean proxy return over the validation reaches (replay).
        val_return: its mean env return over the validation episodes.
        candidates: every confirmed candidate as (rule, replay return, env return).
    """

    rule: CommitRule
    replay_return: float
    val_return: float
    candidates: tuple[tuple[CommitRule, float, float], ...]

    def as_dict(self) -> dict[str, Any]:
        """The ``rules`` entry of a record's online block."""
        return {
            **self.rule.to_dict(),
            "describe": self.rule.describe(),
            "replay_return": self.replay_return,
            "val_return": self.val_return,
            "candidates": [
                {**r.to_dict(), "replay_return": p, "val_return": v} for r, p, v in self.candidates
            ],
        }


def replay_returns(
    rules: list[CommitRule],
    traces: list[np.ndarray],
    reaches: ReachDataset,
    stops: list[Stop] | None = None,
) -> np.ndarray:
    """(n_rules,) mean proxy return of each rule over the reaches (beliefs `traces`), each
    replay cut at its reach's stop when `stops` are given (`val_stops`)."""
    from reach_envs.task import DEFAULT_REWARD_WEIGHTS

    w = DEFAULT_REWARD_WEIGHTS
    out = np.zeros(len(rules))
    per_reach = [None] * len(traces) if stops is None else stops
    for tr, probs, stop in zip(reaches, traces, per_reach, strict=True):
        t = np.asarray(tr.t, dtype=np.float64)
        for k, rule in enumerate(rules):
            out[k] += proxy_return(replay(rule, probs, stop=stop), int(tr.target), t, w)
    return out / max(len(traces), 1)


def val_stops(data: TaskData) -> list[Stop] | None:
    """The stop of each validation reach in a closed-loop handover scene (`handover_stop` on
    the true reach in the validation reaches' layout, the frames the env keeps), None in the
    other scenes."""
    layout = data.val.layout
    if not scene_rules(layout).closed_loop_handover:
        return None
    pairs = zip(data.val_truth, data.val, strict=True)
    return [handover_stop(layout, truth, min(len(truth), len(obs))) for truth, obs in pairs]


def _rate_hz(reaches: ReachDataset) -> float:
    """The reaches' median sampling rate (Hz; `ReachTrajectory.rate_hz`)."""
    rates = [tr.rate_hz for tr in reaches if len(tr) > 1]
    return float(np.median(rates)) if rates else 30.0


def tune_rule(
    predictor: Any, task: Task, data: TaskData, seed: int, val_traces: list[np.ndarray]
) -> TunedRule:
    """The commit rule of `predictor` (fitted on ``data.train``) for this seed, from its
    beliefs `val_traces` on ``data.val`` and validation episodes in the env; no test reach is
    read."""
    from baselines.wrappers import ThresholdCommit

    rules = rule_grid(_rate_hz(data.val))
    scores = replay_returns(rules, val_traces, data.val, val_stops(data))
    order = np.argsort(-scores, kind="stable")  # the grid lists simpler rules first
    picks = [int(k) for k in order[: task.online.confirm_candidates]]
    pred = ReplayOrLive(predictor, val_traces, data.val)
    plan = val_plan(task, data, seed)
    env = make_env(task, data.val_truth, data.val)
    confirmed = []
    try:
        for k in picks:

            def policy_for(i: int, rule: CommitRule = rules[k]) -> ThresholdCommit:
                pred.expect(i)
                return ThresholdCommit.from_rule(pred, rule, data.val.layout)

            infos = run_plan(env, policy_for, plan, data.val_priors)
            confirmed.append(
                (rules[k], float(scores[k]), float(np.mean([i["reward"] for i in infos])))
            )
    finally:
        env.close()
    best = max(confirmed, key=lambda c: (round(c[2], 9), c[1]))
    return TunedRule(best[0], best[1], best[2], tuple(confirmed))
