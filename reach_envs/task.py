"""`ReachTask`: reward terms, conflict bookkeeping and the episode's decision logic.

Kept free of PyBullet: the env feeds it commits, separations and the end-of-episode workload.
Times in seconds since the reach's first frame, distances in metres.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

from human_models.ergonomics import ALPHA_TI, mental_workload, tolerance_index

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


@dataclass
class EpisodeState:
    """Everything the task tracks in one episode."""

    true_target: int = 0
    reach_end_s: float = 1.0
    commitment: int = -1  # target index, -1 = none
    decision_time_s: float = math.nan
    n_commits: int = 0
    recommits: int = 0
    wrong_commits: int = 0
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
        if target == st.commitment:
            return False
        if st.commitment >= 0:
            st.recommits += 1
            st.terms["recommit"] -= self.weights["recommit"]
        st.n_commits += 1
        if target != st.true_target:
            st.wrong_commits += 1
        st.commitment = int(target)
        st.decision_time_s = float(t_s)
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
        return st.decision_time_s / max(st.reach_end_s, 1e-9)

    def finish(self, pwl: float, duration_s: float) -> None:
        """End of episode: correctness, earliness and the ergonomic term."""
        st = self.state
        if st.done:
            return
        st.done = True
        w = self.weights
        if self.correct:
            st.terms["correct"] += w["correct"]
            st.terms["early"] += w["early"] * max(0.0, 1.0 - self.decision_fraction)
        else:
            st.terms["correct"] -= w["correct"]
        st.pwl = float(pwl)
        st.mwl = mental_workload(
            wrong_commits=st.wrong_commits,
            recommits=st.recommits,
            wait_s=st.wait_s,
            near_misses=st.near_misses,
            duration_s=max(duration_s, 1e-6),
        )
        st.ti = tolerance_index(st.pwl, st.mwl, self.alpha_ti)
        st.terms["ergo"] -= w["ergo"] * st.ti / 100.0

    def reward(self) -> float:
        return float(sum(self.state.terms.values()))

    def info(self, separation_cap_m: float) -> dict:
        """The step's info; ``-1.0`` stands for "not yet" (no commit: decision time and fraction;
        before the episode's end: pwl, mwl, ti), so infos compare equal across equal rollouts."""
        st = self.state
        terms = dict(st.terms)
        nan = math.isnan
        fraction = st.decision_time_s / max(st.reach_end_s, 1e-9)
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
