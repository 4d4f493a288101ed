"""Commit rules on a stream of beliefs, and their replay over recorded belief traces.

A `CommitRule` turns the belief after each sensor frame into the robot's commitment:

- wait until the top target probability reaches ``threshold`` and at least ``min_frames``
  frames have arrived (an earliest commit the robot can know online: the reach's duration is
  not known before it ends);
- then commit to the top target;
- with ``recommit_margin`` set, re-commit whenever the top target is another one, its
  probability reaches ``threshold`` and exceeds the committed target's by the margin
  (hysteresis); without it the first commit is final.

`CommitRule.decide` is the online step (`baselines.wrappers.ThresholdCommit` calls it);
`replay` applies a rule to a whole (T, K) trace at once and gives the same commits (tested
against the online step). `replay_terms` scores a replay with the env's own reward functions
(`reach_envs.task.episode_terms`) on the terms that do not need the physics (correctness,
earliness, re-commits and the mental workload of the commits inside the ergonomic term), and
`proxy_return` sums them, which is what makes tuning a rule on validation reaches cheap.

In the closed-loop handover the env takes no commit after a correct one re-targets the hand
(`reach_envs.task.closed_loop_stop`); `replay` given a `Stop` (`handover_stop` builds the
handover's from the reach) cuts its commits at that frame as the env does.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from human_models.data import ReachTrajectory
from human_models.layouts import Layout
from reach_envs.task import closed_loop_stop, episode_terms

#: ``stop(frame, commitment)``: whether the env takes no commit after `frame`, the commitment
#: after that frame's action being `commitment` (>= 0)
Stop = Callable[[int, int], bool]


@dataclass(frozen=True)
class CommitRule:
    """A threshold commit rule (module docstring).

    Attributes:
        threshold: top probability needed to commit, in [0, 1] (0 = commit at the first frame).
        min_frames: sensor frames that must have arrived before the first commit (>= 1 counts
            the first frame).
        recommit_margin: re-commit margin in (0, 1], or None for commit-once.
    """

    threshold: float = 0.8
    min_frames: int = 1
    recommit_margin: float | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.threshold <= 1.0:
            raise ValueError(f"threshold must be in [0, 1], got {self.threshold}")
        if self.min_frames < 1:
            raise ValueError(f"min_frames must be >= 1, got {self.min_frames}")
        m = self.recommit_margin
        if m is not None and not 0.0 < m <= 1.0:
            raise ValueError(f"recommit_margin must be in (0, 1] or None, got {m}")

    @property
    def recommits(self) -> bool:
        """Whether the rule may change its commitment."""
        return self.recommit_margin is not None

    def decide(self, probs: np.ndarray, n_frames: int, committed: int | None) -> int | None:
        """The commitment after `n_frames` frames with belief `probs` (K,), given the current
        one (None = none yet): the new target, or `committed` unchanged."""
        if n_frames < self.min_frames:
            return committed
        top = int(np.argmax(probs))
        p_top = float(probs[top])
        if p_top < self.threshold:
            return committed
        if committed is None:
            return top
        if self.recommit_margin is None or top == committed:
            return committed
        if p_top - float(probs[committed]) >= self.recommit_margin:
            return top
        return committed

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CommitRule:
        """Inverse of `to_dict` (unknown keys raise `TypeError`)."""
        return cls(**dict(d))

    def describe(self) -> str:
        """One line for tables, e.g. ``p≥0.80, ≥3 frames, re-commit +0.25``."""
        rc = "once" if self.recommit_margin is None else f"re-commit +{self.recommit_margin:.2f}"
        return f"p≥{self.threshold:.2f}, ≥{self.min_frames} frames, {rc}"


@dataclass(frozen=True)
class Replay:
    """The commits of a rule over one trace: ``(frame index, target)`` in order."""

    commits: tuple[tuple[int, int], ...]

    @property
    def final(self) -> int | None:
        """The final commitment (None: never committed)."""
        return self.commits[-1][1] if self.commits else None

    @property
    def final_frame(self) -> int | None:
        """The frame of the commit to the final target."""
        return self.commits[-1][0] if self.commits else None

    @property
    def recommits(self) -> int:
        return max(0, len(self.commits) - 1)


def replay(
    rule: CommitRule, probs: np.ndarray, last_frame: int | None = None, stop: Stop | None = None
) -> Replay:
    """The commits of `rule` on the (T, K) trace `probs` (row j: the belief after frame j),
    deciding on frames ``0 .. last_frame`` (default ``T - 2``: the env takes no action at a
    reach's last frame) and, with `stop`, on none after the first frame it stops at. Equals
    calling `CommitRule.decide` frame by frame."""
    p = np.asarray(probs, dtype=np.float64)
    end = p.shape[0] - 2 if last_frame is None else int(last_frame)
    rep = _replay(rule, p, end)
    return rep if stop is None else cut_at_stop(rep, stop, end)


def _replay(rule: CommitRule, p: np.ndarray, end: int) -> Replay:
    """`replay` on frames ``0 .. end`` without a stop."""
    if end < 0:
        return Replay(())
    p = p[: end + 1]
    top = np.argmax(p, axis=1)
    p_top = p[np.arange(p.shape[0]), top]
    ok = p_top >= rule.threshold
    ok[: rule.min_frames - 1] = False
    hits = np.flatnonzero(ok)
    if hits.size == 0:
        return Replay(())
    j = int(hits[0])
    commits = [(j, int(top[j]))]
    if rule.recommit_margin is None:
        return Replay(tuple(commits))
    while True:
        c = commits[-1][1]
        rest = slice(j + 1, None)
        cand = ok[rest] & (top[rest] != c) & (p_top[rest] - p[rest, c] >= rule.recommit_margin)
        nxt = np.flatnonzero(cand)
        if nxt.size == 0:
            return Replay(tuple(commits))
        j = j + 1 + int(nxt[0])
        commits.append((j, int(top[j])))


def cut_at_stop(rep: Replay, stop: Stop, end: int) -> Replay:
    """The commits of `rep` up to the first frame (at most `end`) after which `stop` says the env
    takes no commit: the commitment during frames ``j .. next commit - 1`` is the one of j."""
    commits = rep.commits
    for i, (j, target) in enumerate(commits):
        until = commits[i + 1][0] if i + 1 < len(commits) else end + 1
        if any(stop(k, target) for k in range(j, until)):
            return Replay(commits[: i + 1])
    return rep


def handover_stop(layout: Layout, truth: ReachTrajectory, n_frames: int | None = None) -> Stop:
    """The closed-loop handover's `Stop` (`reach_envs.task.closed_loop_stop`) on the true reach
    `truth` of `layout`, as the env plays it: its first `n_frames` frames (default all; the env
    keeps ``min(len(truth), len(observed))``)."""
    hand = np.asarray(truth.hand[:n_frames], dtype=np.float64)
    true_target = int(truth.target)

    def stop(frame: int, commitment: int) -> bool:
        return closed_loop_stop(layout, hand, frame, commitment, true_target)

    return stop


def replay_terms(
    rep: Replay, target: int, t: np.ndarray, weights: Mapping[str, float]
) -> dict[str, float]:
    """The env's return terms (`reach_envs.task.REWARD_TERMS`) of `rep` on a reach with true
    `target` and frame times `t` (s), from `reach_envs.task.episode_terms`, the functions the
    env pays with: ``correct``, ``early``, ``recommit`` and ``ergo`` without the physics
    (`reach_envs.task.NO_PHYSICS`: the mental workload of the wrong commits and re-commits);
    ``conflict`` (0 here), waiting, near misses and the physical workload are left to the env."""
    t = np.asarray(t, dtype=np.float64) - float(t[0])
    commits = [(float(t[j]), k) for j, k in rep.commits]
    return episode_terms(commits, int(target), float(t[-1]), weights)


def proxy_return(rep: Replay, target: int, t: np.ndarray, weights: Mapping[str, float]) -> float:
    """The sum of `replay_terms` (the env's return without the physics; ``conflict`` is 0)."""
    r = replay_terms(rep, target, t, weights)
    # summed in this order, the scores the committed boards were tuned with, to the last bit
    return float(r["recommit"] + r["ergo"] + r["correct"] + r["early"])


def rule_grid(rate_hz: float) -> list[CommitRule]:
    """The rules a tuning searches: thresholds 0 (at once) and 0.3–0.99, earliest commits of
    0–0.5 s after the reach's first frame (as frame counts at `rate_hz`), commit-once and
    re-commit margins 0.1, 0.25, 0.5."""
    thresholds = (0.0, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95, 0.99)
    waits_s = (0.0, 0.05, 0.1, 0.2, 0.3, 0.5)
    frames = sorted({1 + math.floor(w * rate_hz + 1e-9) for w in waits_s})
    margins: tuple[float | None, ...] = (None, 0.1, 0.25, 0.5)
    return [CommitRule(th, mf, m) for m in margins for mf in frames for th in thresholds]
