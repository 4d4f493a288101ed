"""The commit score: commit rules replayed and run online agree, tuning reads no test reach,
episodes are paired, the normalisation's ends, and overconfidence costs score."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from baselines.base import Belief, Frame, frames_of
from baselines.commit_rules import CommitRule, replay, rule_grid
from baselines.reference import Oracle
from leaderboard.execution.entries import Entry
from leaderboard.execution.runner import run_suite
from leaderboard.protocol.commit_score import normalised
from leaderboard.protocol.data import prepare_task
from leaderboard.protocol.online import _Never, _Oracle, paired_episodes
from leaderboard.protocol.suites import QUICK, Suite
from leaderboard.protocol.task_protocol import OnlineSpec
from leaderboard.protocol.tuning import tune_rule
from leaderboard.trust.sandbox import FactorySpec

pytestmark = pytest.mark.slow  # paired episodes of every scene

FIX = Path(__file__).parent / "fixtures" / "commit_predictors.py"


def _online_commits(rule: CommitRule, probs: np.ndarray) -> list[tuple[int, int]]:
    """`CommitRule.decide` frame by frame, as the online policy does."""
    out, c = [], None
    for j in range(probs.shape[0] - 1):  # no action at the reach's last frame
        new = rule.decide(probs[j], j + 1, c)
        if new is not None and new != c:
            out.append((j, new))
            c = new
    return out


@pytest.mark.parametrize("seed", range(6))
def test_replay_equals_the_online_rule(seed: int) -> None:
    rng = np.random.default_rng(seed)
    probs = rng.dirichlet(np.full(4, 0.3), size=60)
    for rule in rule_grid(120.0)[::7]:
        assert list(replay(rule, probs).commits) == _online_commits(rule, probs), rule


def test_hysteresis_recommits_only_by_the_margin() -> None:
    probs = np.array([[0.9, 0.1], [0.45, 0.55], [0.2, 0.8], [0.1, 0.9], [0.5, 0.5]])
    assert replay(CommitRule(0.5), probs).commits == ((0, 0),)
    assert replay(CommitRule(0.5, recommit_margin=0.5), probs).commits == ((0, 0), (2, 1))
    assert replay(CommitRule(0.5, recommit_margin=0.05), probs).commits == ((0, 0), (1, 1))
    assert replay(CommitRule(0.5, min_frames=3), probs).commits == ((2, 1),)


def _small(name: str, n_episodes: int = 6) -> object:
    """A quick task with `n_episodes` paired episodes and a short confirmation."""
    online = OnlineSpec(n_episodes, confirm_candidates=1, confirm_episodes=2)
    return dataclasses.replace(QUICK.task(name), online=online)


@pytest.mark.parametrize("name", QUICK.task_names)
def test_normalisation_gives_oracle_100_and_never_0(name: str) -> None:
    task = _small(name)
    data = prepare_task(task, 0)
    never = paired_episodes(task, data, 0, None, lambda i: _Never())
    targets = data.test.targets
    oracle = paired_episodes(task, data, 0, None, lambda i: _Oracle(int(targets[i])))
    cols = {k: np.array([getattr(e, k) for e in never]) for k in ("reward", "r_none", "r_oracle")}
    assert normalised(cols["reward"], cols["r_none"], cols["r_oracle"]) == pytest.approx(0.0)
    r = np.array([e.reward for e in oracle])
    assert normalised(r, cols["r_none"], cols["r_oracle"]) == pytest.approx(100.0)
    assert all(not data.person_seen[e.reach] for e in oracle)  # new people only


class _Recorder(Oracle):
    """Records the first frame of every reach it is reset for and streamed (an oracle, so that
    its tuned rule commits at once and the handover's hand re-targets: the env then streams
    frames no offline pass recorded, and the live predictor is called)."""

    def __init__(self) -> None:
        super().__init__()
        self.seen: list[np.ndarray] = []
        self._first = True

    def _reset(self) -> None:
        super()._reset()
        self._first = True

    def _update(self, frame: Frame) -> Belief:
        if self._first:
            self.seen.append(np.asarray(frame.hand, float).copy())
            self._first = False
        return super()._update(frame)


def test_tuning_never_reads_a_test_reach() -> None:
    # closed loop: tuning runs the live predictor in the env once the hand re-targets
    task = dataclasses.replace(QUICK.task("handover"), online=OnlineSpec(6, 2, 12))
    data = prepare_task(task, 0)
    rec = _Recorder().fit(data.train)
    traces = []
    for tr in data.val:
        rec.reset(data.val.layout, start=tr.start if tr.start >= 0 else None)
        rec.set_label(int(tr.target))
        traces.append(np.array([rec.update(f).probs for f in frames_of(tr)]))
    rec.seen.clear()
    tuned = tune_rule(rec, task, data, 0, traces)
    assert isinstance(tuned.rule, CommitRule)
    assert rec.seen, "the handover's re-targeted episodes should have gone live"
    firsts_test = [frames_of(tr)[0].hand for tr in data.test]
    firsts_val = [frames_of(tr)[0].hand for tr in data.val]
    for h in rec.seen:
        assert not any(np.array_equal(h, t, equal_nan=True) for t in firsts_test)
        assert any(np.array_equal(h, v, equal_nan=True) for v in firsts_val)


@pytest.fixture(scope="module")
def confidence_records() -> dict[str, dict]:
    # the scene itself and the default people: the data this property was measured on (on a
    # drawn copy the nearest direction's early top is right often enough to tie, 81 to 80)
    task = dataclasses.replace(
        QUICK.task("sort_bins"), online=OnlineSpec(24, 2, 8), population=None, draw_layouts=False
    )
    suite = Suite("tiny", "test-1", (task,), "tests only")
    entries = [Entry(n, FactorySpec(f"{FIX}:{n}"), "submission") for n in ("cautious", "confident")]
    entries.append(Entry("random", FactorySpec.builtin("random"), "builtin"))
    return {r["name"]: r for r in run_suite(entries, suite, progress=False)}


def test_paired_episodes_are_identical_across_predictors(confidence_records) -> None:
    blocks = [r["tasks"]["sort_bins"]["online"]["per_episode"] for r in confidence_records.values()]
    for k in ("seed", "reach", "env_seed", "r_none", "r_oracle"):
        assert all(b[k] == blocks[0][k] for b in blocks[1:]), k


def test_confident_and_wrong_early_scores_below_cautious(confidence_records) -> None:
    score = {
        n: r["tasks"]["sort_bins"]["online"]["score"]["mean"] for n, r in confidence_records.items()
    }
    assert score["confident"] < score["cautious"]
    assert score["random"] < score["cautious"]
    assert all(r["overall"]["score_name"] == "commit_score" for r in confidence_records.values())
