"""The commit score: how well a robot that uses the predictor commits, normalised per task.

Every predictor of a task is run on the same paired test episodes (the same test reaches, env
seeds and sensor noise; `leaderboard.protocol.online`), and so are two reference policies: never
committing (return ``R_none``) and the oracle that commits to the true target at once
(``R_oracle``). The commit score of a task is the normalised mean return

    100 · (R − R_none) / (R_oracle − R_none)

(0 = never committing, 100 = the oracle), with a 95 % CI from a paired bootstrap over seeds and
episodes (the three returns of an episode are resampled together). The overall commit score is
the mean over tasks; its CI averages independent per-task bootstrap replicates.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from human_models.stats import MeanCI, bootstrap_ci, paired_bootstrap_ci

COMMIT_SCORE = "commit_score"
COMMIT_DOC = (
    "commit score: 100·(R − R_none)/(R_oracle − R_none), the mean env return R of the tuned "
    "commit rule on paired test episodes, normalised by never committing (0) and the oracle (100)"
)


@dataclass(frozen=True)
class Episode:
    """One online test episode and the two reference returns of the same episode.

    Attributes:
        reach: index of the replayed test reach; seed: the task seed; env_seed: the env's.
        correct, conflict, committed: 1.0 or 0.0.
        decision_time_s, decision_fraction: the commit to the final target, s from the reach
            start and fraction of the reach (NaN: no commit).
        reward: the episode's return; ti: the tolerance index; recommits: commitment changes.
        r_none, r_oracle: the returns of never committing and of the oracle on this episode.
    """

    reach: int
    seed: int
    env_seed: int
    correct: float
    conflict: float
    committed: float
    decision_time_s: float
    decision_fraction: float
    reward: float
    ti: float
    recommits: float
    r_none: float
    r_oracle: float


#: per-episode columns reported with CIs, and their scale (100: in %)
ONLINE_COLUMNS: dict[str, float] = {
    "reward": 1.0,
    "correct": 100.0,
    "decision_time_s": 1.0,
    "decision_fraction": 1.0,
    "conflict": 100.0,
    "ti": 1.0,
    "recommits": 1.0,
    "committed": 100.0,
}


def normalised(r: np.ndarray, r_none: np.ndarray, r_oracle: np.ndarray) -> float:
    """``100 · (mean r − mean r_none) / (mean r_oracle − mean r_none)`` (NaN if the references
    tie)."""
    span = float(np.mean(r_oracle) - np.mean(r_none))
    if not abs(span) > 1e-12:
        return math.nan
    return 100.0 * float(np.mean(r) - np.mean(r_none)) / span


def commit_score(episodes: Sequence[Episode], *, seed: int = 0) -> tuple[MeanCI, np.ndarray]:
    """The commit score of `episodes` with its paired-bootstrap CI (groups: seeds), and the
    bootstrap replicates."""
    cols = [np.array([getattr(e, k) for e in episodes]) for k in ("reward", "r_none", "r_oracle")]
    groups = np.array([e.seed for e in episodes])
    value, lo, hi, reps = paired_bootstrap_ci(normalised, cols, groups, seed=seed)
    return MeanCI(value, lo, hi, len(episodes)), reps


@dataclass(frozen=True)
class OnlineResult:
    """The online part of a task: the commit policy on the paired test episodes.

    Attributes:
        policy: what committed (the tuned rule's class, or a submitted policy).
        rules: per seed the tuned rule and its validation returns (empty for a policy).
        episodes: every test episode.
        score: the commit score with its CI.
        stats: per `ONLINE_COLUMNS` field a mean with CI (decision times over committed
            episodes only).
    """

    policy: str
    rules: tuple[dict[str, Any], ...]
    episodes: tuple[Episode, ...]
    score: MeanCI
    stats: dict[str, MeanCI]

    @classmethod
    def of(
        cls, episodes: Sequence[Episode], policy: str, rules: Sequence[Mapping[str, Any]] = ()
    ) -> OnlineResult:
        """Pool the test `episodes` of a task (CIs resample seeds, then episodes)."""
        g = np.array([e.seed for e in episodes])
        stats = {
            k: bootstrap_ci(np.array([getattr(e, k) for e in episodes], float) * scale, g)
            for k, scale in ONLINE_COLUMNS.items()
        }
        score, _ = commit_score(episodes)
        return cls(policy, tuple(dict(r) for r in rules), tuple(episodes), score, stats)

    def as_dict(self) -> dict[str, Any]:
        """The ``online`` block of a task in a record."""
        ref = {
            k: float(np.mean([getattr(e, k) for e in self.episodes]))
            for k in ("r_none", "r_oracle")
        }
        cols = (
            "seed",
            "reach",
            "env_seed",
            "reward",
            "r_none",
            "r_oracle",
            "correct",
            "decision_fraction",
            "decision_time_s",
        )
        return {
            "policy": self.policy,
            "rules": list(self.rules),
            "n_episodes": len(self.episodes),
            "score": {"name": COMMIT_SCORE, "doc": COMMIT_DOC, **_ci(self.score)},
            **{k: _ci(v) for k, v in self.stats.items()},
            "reference": ref,
            "per_episode": {k: [getattr(e, k) for e in self.episodes] for k in cols},
        }


def _ci(ci: MeanCI) -> dict[str, Any]:
    return {"mean": ci.mean, "ci": [ci.lo, ci.hi]}


def overall_commit_score(blocks: Sequence[Mapping[str, Any]]) -> dict[str, Any] | None:
    """Mean commit score over the task blocks of a record that have an online part, with a 95 %
    CI from independent per-task paired bootstraps of the stored per-episode returns (task i
    uses bootstrap seed i); None when no task has one."""
    scores, reps = [], []
    for i, b in enumerate(blocks):
        on = b.get("online") or {}
        pe = on.get("per_episode")
        if not pe:
            continue
        cols = [np.array(pe[k], dtype=np.float64) for k in ("reward", "r_none", "r_oracle")]
        value, _, _, r = paired_bootstrap_ci(normalised, cols, np.array(pe["seed"]), seed=i)
        scores.append(value)
        reps.append(r)
    if not scores:
        return None
    lo, hi = np.nanquantile(np.mean(reps, axis=0), [0.025, 0.975])
    return {"score": float(np.mean(scores)), "ci": [float(lo), float(hi)], "n_tasks": len(scores)}
