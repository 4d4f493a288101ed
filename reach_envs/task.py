"""`ReachTask`: reward terms, conflict bookkeeping and the episode's decision logic.

Kept free of PyBullet: the env feeds it commits, separations and the end-of-episode workload.
Times in seconds since the reach's first frame, distances in metres.

The commit and end-of-reach terms are pure functions (`commit_step` with `recommit_term`, and
`end_terms`), so that a replay of commits without the env (`episode_terms`, with which
`baselines.commit_rules` tunes commit rules) pays exactly what the env pays for them; only what
needs the physics (``conflict``, and the physical workload, waiting and near misses inside
``ergo``) is left to the env. The closed-loop handover's stop (`closed_loop_stop`: after a
correct commit the hand re-targets to the gripper and the env takes no further commit) is a pure
function of the reach and the commitment too, so a replay cuts its commits where the env does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from human_models.ergonomics import ALPHA_TI, mental_workload, tolerance_index
from human_models.layouts import Layout

#: Reward terms, in the order they are reported.
REWARD_TERMS: tuple[str, ...] = ("correct", "early", "conflict", "recommit", "ergo")
#: Default weights (documented in the env docstring).
DEFAULT_REWARD_WEIGHTS: dict[str, float] = {
    "correct": 1.0,
    "early": 0.5,
    "conflict": 1.0,
    "recommit": 0.1,
    "ergo": 0.2,
}
#: Safety margin between robot and human arm (m). The idea is ISO/TS 15066's speed-and-separation
#: monitoring: keep a protective separation distance; 0.10 m stands for its intrusion/uncertainty
#: terms with a slow robot.
DEFAULT_SAFETY_MARGIN_M = 0.10
#: Time (s) an episode may run past the reach's end for the robot to finish (the default of
#: `ReachEnv`'s ``max_hold_s``).
DEFAULT_MAX_HOLD_S = 3.0


def validate_weights(weights: Mapping[str, float] | None) -> dict[str, float]:
    """The defaults updated with `weights`; an unknown name raises `ValueError`."""
    out = dict(DEFAULT_REWARD_WEIGHTS)
    if weights is None:
        return out
    unknown = sorted(set(weights) - set(REWARD_TERMS))
    if unknown:
        raise ValueError(f"unknown reward weight(s) {unknown}; expected names in {REWARD_TERMS}")
    for k, v in weights.items():
        v = float(v)
        if not math.isfinite(v) or v < 0:
            raise ValueError(f"reward weight {k!r} must be a finite number >= 0, got {v!r}")
        out[k] = v
    return out


@dataclass(frozen=True)
class CommitRecord:
    """An episode's commits so far, as the reward reads them.

    Attributes:
        commitment: the committed target index, -1 = none.
        decision_time_s: time (s) of the commit to the current target (NaN: none).
        n_commits: changes of commitment, the first commit included.
        recommits: changes of an earlier commitment.
        wrong_commits: commits to a target other than the true one.
    """

    commitment: int = -1
    decision_time_s: float = math.nan
    n_commits: int = 0
    recommits: int = 0
    wrong_commits: int = 0


@dataclass(frozen=True)
class Workload:
    """The env's physical measurements that enter ``ergo`` (none of them known to a replay).

    Attributes:
        pwl: physical workload of the executed reach (Strain Index scale, dimensionless).
        wait_s: time (s) the person waited for the robot after the reach.
        near_misses: dips of the robot–human separation below the safety margin.
        duration_s: the episode's duration (s), the denominator of the waiting fraction.
    """

    pwl: float = 0.0
    wait_s: float = 0.0
    near_misses: int = 0
    duration_s: float = 1.0


#: What a replay of commits without the env assumes: no physical workload, waiting or near miss
#: (the waiting fraction is then 0 whatever the duration).
NO_PHYSICS = Workload()


@dataclass(frozen=True)
class EndTerms:
    """The end-of-episode reward terms and the workloads behind ``ergo``."""

    correct: float
    early: float
    ergo: float
    pwl: float
    mwl: float
    ti: float


def commit_step(record: CommitRecord, target: int, t_s: float, true_target: int) -> CommitRecord:
    """The record after a commit to `target` at `t_s` (s); committing to the current target
    changes nothing (the same record is returned)."""
    if target == record.commitment:
        return record
    return CommitRecord(
        commitment=int(target),
        decision_time_s=float(t_s),
        n_commits=record.n_commits + 1,
        recommits=record.recommits + int(record.commitment >= 0),
        wrong_commits=record.wrong_commits + int(target != true_target),
    )


def recommit_term(recommits: int, weights: Mapping[str, float]) -> float:
    """The ``recommit`` term of `recommits` changes of an earlier commitment: ``-w`` each."""
    return -weights["recommit"] * recommits


def decision_fraction(decision_time_s: float, reach_end_s: float) -> float:
    """The decision time over the reach's duration (NaN without a commit)."""
    return decision_time_s / max(reach_end_s, 1e-9)


def end_terms(
    record: CommitRecord,
    true_target: int,
    reach_end_s: float,
    weights: Mapping[str, float],
    workload: Workload = NO_PHYSICS,
    alpha_ti: float = ALPHA_TI,
) -> EndTerms:
    r"""The end-of-episode terms (`ReachTask`'s docstring): ``correct`` $\pm w$, ``early``
    $w\,(1 - f_d)$ if correct, ``ergo`` $-w\cdot\mathrm{TI}/100$ with
    $\mathrm{TI} = \alpha\cdot\mathrm{PWL} + \mathrm{MWL}$ (`human_models.ergonomics`)."""
    w = weights
    if record.commitment == true_target:
        frac = decision_fraction(record.decision_time_s, reach_end_s)
        correct, early = w["correct"], w["early"] * max(0.0, 1.0 - frac)
    else:
        correct, early = -w["correct"], 0.0
    pwl = float(workload.pwl)
    mwl = mental_workload(
        wrong_commits=record.wrong_commits,
        recommits=record.recommits,
        wait_s=workload.wait_s,
        near_misses=workload.near_misses,
        duration_s=max(workload.duration_s, 1e-6),
    )
    ti = tolerance_index(pwl, mwl, alpha_ti)
    return EndTerms(correct, early, -w["ergo"] * ti / 100.0, pwl, mwl, ti)


def episode_terms(
    commits: Sequence[tuple[float, int]],
    true_target: int,
    reach_end_s: float,
    weights: Mapping[str, float],
    workload: Workload = NO_PHYSICS,
) -> dict[str, float]:
    """The env's return terms (`REWARD_TERMS`) of an episode whose commits are
    ``(time s, target)`` in order, on a reach of `reach_end_s` s; ``conflict`` is 0 (the
    physics decides it) and ``ergo`` has the given `workload` (default `NO_PHYSICS`)."""
    record = CommitRecord()
    for t_s, target in commits:
        record = commit_step(record, int(target), float(t_s), int(true_target))
    end = end_terms(record, int(true_target), float(reach_end_s), weights, workload)
    terms = dict.fromkeys(REWARD_TERMS, 0.0)
    terms.update(correct=end.correct, early=end.early, ergo=end.ergo)
    terms["recommit"] = recommit_term(record.recommits, weights)
    return terms


def handover_point(layout: Layout, target: int) -> np.ndarray:
    """(3,) the handover point of `target` (m, world frame): ``layout.robot_goals[target, :3]``."""
    return np.asarray(layout.robot_goals[target, :3], dtype=np.float64)


def closed_loop_stop(
    layout: Layout, hand_m: np.ndarray, frame: int, commitment: int, true_target: int
) -> bool:
    """Whether the closed-loop handover (`SceneRules.closed_loop_handover`) takes no commit after
    `frame`, the commitment after that frame's action being `commitment`: the hand then
    re-targets to the gripper at frame ``frame + 1``.

    True when the commitment is the true target, frame ``frame + 1`` is not one of the reach's
    last two (`hand_m`: the (n, 3) true hand path, m) and the hand there has not passed the
    handover point (`handover_point`): it is farther from the target than that point is. No
    robot state enters, so a replay of commits decides it from the reach alone.
    """
    k = frame + 1
    if commitment != true_target or k >= len(hand_m) - 2:
        return False
    bowl, meet = layout.targets[true_target], handover_point(layout, true_target)
    return not np.linalg.norm(hand_m[k] - bowl) <= np.linalg.norm(meet - bowl)


@dataclass
class EpisodeState:
    """Everything the task tracks in one episode."""

    true_target: int = 0
    reach_end_s: float = 1.0
    record: CommitRecord = field(default_factory=CommitRecord)
    conflict: bool = False
    near_misses: int = 0
    below: bool = False
    min_separation_m: float = math.inf
    wait_s: float = 0.0
    done: bool = False
    pwl: float = math.nan
    mwl: float = math.nan
    ti: float = math.nan
    terms: dict[str, float] = field(default_factory=lambda: dict.fromkeys(REWARD_TERMS, 0.0))

    @property
    def commitment(self) -> int:
        """The committed target index, -1 = none."""
        return self.record.commitment

    @property
    def decision_time_s(self) -> float:
        return self.record.decision_time_s

    @property
    def recommits(self) -> int:
        return self.record.recommits

    @property
    def wrong_commits(self) -> int:
        return self.record.wrong_commits

    @property
    def n_commits(self) -> int:
        return self.record.n_commits


class ReachTask:
    r"""Reward and episode logic of a commit-to-a-target task.

    Reward terms (weights $w$; each reported in ``info``):

    - ``correct``: at the episode's end, $+w$ if the final commitment is the true target,
      $-w$ if it is wrong or there was none by the deadline (the reach's end).
    - ``early``: at the end, if correct, $w\,(1 - f_d)$ where the decision fraction $f_d$ is
      the time of the commit to the final target over the reach duration.
    - ``conflict``: $-w$ once, at the first moment the separation falls below the margin.
    - ``recommit``: $-w$ for each change of commitment.
    - ``ergo``: at the end, $-w \cdot \mathrm{TI} / 100$ with the tolerance-index proxy
      $\mathrm{TI} = \alpha \cdot \mathrm{PWL} + \mathrm{MWL}$.

    The commit and end terms are `commit_step`, `recommit_term` and `end_terms`.
    """

    def __init__(
        self,
        weights: Mapping[str, float] | None = None,
        safety_margin_m: float = DEFAULT_SAFETY_MARGIN_M,
        alpha_ti: float = ALPHA_TI,
    ) -> None:
        if not (math.isfinite(safety_margin_m) and safety_margin_m > 0):
            raise ValueError(f"safety_margin_m must be > 0 metres, got {safety_margin_m!r}")
        self.weights = validate_weights(weights)
        self.safety_margin_m = float(safety_margin_m)
        self.alpha_ti = float(alpha_ti)
        self.state = EpisodeState()

    def reset(self, true_target: int, reach_end_s: float) -> None:
        self.state = EpisodeState(true_target=int(true_target), reach_end_s=float(reach_end_s))

    def begin_step(self) -> None:
        for k in REWARD_TERMS:
            self.state.terms[k] = 0.0

    def commit(self, target: int, t_s: float) -> bool:
        """Register a commit to `target` at `t_s`. Returns True if the commitment changed."""
        st = self.state
        record = commit_step(st.record, target, t_s, st.true_target)
        if record is st.record:
            return False
        changes = record.recommits - st.record.recommits
        st.record = record
        st.terms["recommit"] += recommit_term(changes, self.weights)
        return True

    def observe_separation(self, separation_m: float) -> None:
        """Feed the robot–human separation (m) of this step: a first dip below the margin is a
        near miss, the episode's first one also a conflict."""
        st = self.state
        st.min_separation_m = min(st.min_separation_m, separation_m)
        below = separation_m < self.safety_margin_m
        if below and not st.below:
            st.near_misses += 1
            if not st.conflict:
                st.conflict = True
                st.terms["conflict"] -= self.weights["conflict"]
        st.below = below

    @property
    def correct(self) -> bool:
        return self.state.commitment == self.state.true_target

    @property
    def decision_fraction(self) -> float:
        st = self.state
        return decision_fraction(st.decision_time_s, st.reach_end_s)

    def finish(self, pwl: float, duration_s: float) -> None:
        """End of episode (`end_terms`): correctness, earliness and the ergonomic term, with the
        physical workload `pwl` and the episode's `duration_s` (s)."""
        st = self.state
        if st.done:
            return
        st.done = True
        workload = Workload(float(pwl), st.wait_s, st.near_misses, duration_s)
        end = end_terms(
            st.record, st.true_target, st.reach_end_s, self.weights, workload, self.alpha_ti
        )
        st.terms["correct"] += end.correct
        st.terms["early"] += end.early
        st.terms["ergo"] += end.ergo
        st.pwl, st.mwl, st.ti = end.pwl, end.mwl, end.ti

    def reward(self) -> float:
        return float(sum(self.state.terms.values()))

    def info(self, separation_cap_m: float) -> dict:
        """The step's info; ``-1.0`` stands for "not yet" (no commit: decision time and fraction;
        before the episode's end: pwl, mwl, ti), so infos compare equal across equal rollouts."""
        st = self.state
        terms = dict(st.terms)
        nan = math.isnan
        fraction = decision_fraction(st.decision_time_s, st.reach_end_s)
        out = {
            "true_target": st.true_target,
            "commitment": st.commitment,
            "decision_time_s": -1.0 if nan(st.decision_time_s) else float(st.decision_time_s),
            "decision_fraction": -1.0 if nan(fraction) else float(fraction),
            "correct": st.commitment == st.true_target,
            "conflict": st.conflict,
            "min_separation_m": min(st.min_separation_m, separation_cap_m),
            "recommits": st.recommits,
            "near_misses": st.near_misses,
            "pwl": -1.0 if nan(st.pwl) else float(st.pwl),
            "mwl": -1.0 if nan(st.mwl) else float(st.mwl),
            "ti": -1.0 if nan(st.ti) else float(st.ti),
            "reward_terms": terms,
        }
        for k, v in terms.items():
            out[f"r_{k}"] = v
        return out
