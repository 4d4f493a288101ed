"""Task-level priors and the tolerance-index proxies."""

from __future__ import annotations

import numpy as np
import pytest

import human_models as hm
from human_models.body import BodyModel, skeleton_from_hand
from human_models.ergonomics import (
    ALPHA_TI,
    mental_workload,
    physical_workload,
    tolerance_index,
)
from human_models.prior import TaskPrior, sequence_priors, synthetic_prior, task_sequences
from human_models.synthesis import minimum_jerk, synthesize


def test_markov_prior_fit_counts():
    prior = TaskPrior.fit([[0, 1, 2], [0, 1, 1]], 3, alpha=0.0)
    assert np.allclose(prior.probs([]), [1, 0, 0])
    assert np.allclose(prior.probs([0]), [0, 1, 0])
    assert np.allclose(prior.probs([0, 1]), [0, 0.5, 0.5])
    with pytest.raises(ValueError):
        prior.probs([5])


def test_prior_from_synthesized_sequences_predicts_the_procedure():
    lay = hm.get_layout("grid_3x3")
    ds = synthesize(lay, n_per_class=20, subjects=2, seed=0, p_follow=0.8)
    prior = TaskPrior.fit_dataset(ds)
    seqs = task_sequences(ds)
    hits = [
        int(np.argmax(prior.probs(s[:i])) == s[i]) for s in seqs.values() for i in range(len(s))
    ]
    assert 0.7 < np.mean(hits) < 0.9  # ≈ p_follow
    pri = sequence_priors(ds, prior)
    assert pri.shape == (len(ds), 9) and np.allclose(pri.sum(1), 1)


@pytest.mark.parametrize("hit_rate", [0.1, 0.3, 0.7, 0.9])
def test_synthetic_prior_hit_rate(hit_rate):
    rng = np.random.default_rng(0)
    tops = [np.argmax(synthetic_prior(3, 12, hit_rate, rng)) == 3 for _ in range(4000)]
    assert abs(np.mean(tops) - hit_rate) < 0.03
    p = synthetic_prior(3, 12, hit_rate, rng)
    assert np.isclose(p.sum(), 1) and np.all(p > 0)


def _reach(distance):
    body = BodyModel.from_height(1.75)
    base = np.zeros(3)
    sh = body.shoulder_height_m("seated")
    p0 = np.array([0.25, -0.2, sh - 0.3])
    p1 = p0 + np.array([distance, 0.0, 0.0])
    t = np.linspace(0, 1.0, 61)
    hand = minimum_jerk(p0, p1, t)
    return skeleton_from_hand(hand, body, base, posture="seated"), t, body


def test_longer_reach_raises_pwl():
    short = physical_workload(*_reach(0.2))
    long = physical_workload(*_reach(0.6))
    assert long > short > 0


def test_wrong_commit_raises_mwl():
    kw = {"recommits": 0, "wait_s": 0.0, "near_misses": 0, "duration_s": 1.0}
    good = mental_workload(wrong_commits=0, **kw)
    bad = mental_workload(wrong_commits=1, **kw)
    assert good == pytest.approx(20.0) and bad > good and bad <= 100
    assert (
        mental_workload(wrong_commits=0, recommits=1, wait_s=0, near_misses=0, duration_s=1) > good
    )
    assert (
        mental_workload(wrong_commits=0, recommits=0, wait_s=0.5, near_misses=0, duration_s=1)
        > good
    )


def test_tolerance_index_formula():
    assert ALPHA_TI == 0.569
    assert tolerance_index(10.0, 30.0) == pytest.approx(0.569 * 10 + 30)
