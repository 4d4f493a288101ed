"""GMM: mixture density against scipy, BIC selection, classification, checkpoints, bad input."""

from __future__ import annotations

import numpy as np
import pytest
from _toy import toy_dataset
from scipy.stats import multivariate_normal

from baselines.base import frames_of
from baselines.gmm import GMM


@pytest.fixture(scope="module")
def data():
    return toy_dataset("grid_2x2", n_per_class=6, seed=2).split(
        "random", n_train_per_class=4, seed=0
    )


@pytest.fixture(scope="module")
def fitted(data) -> GMM:
    return GMM(max_components=3, max_fit_points=300).fit(data[0])


def test_frame_cost_is_mixture_nll(fitted: GMM) -> None:
    f = np.array([0.05, -0.1, 0.02])
    cost = fitted.frame_costs(f)
    st = fitted.get_state()
    for c in range(4):
        n = st["lengths"][c]
        for j in (0, n // 2, n - 1):
            z = np.r_[j / (n - 1) * fitted.config.time_scale, f]
            comps = range(int(fitted.n_components[c]))
            cov = [np.linalg.inv(st["precisions"][c, m]) for m in comps]
            dens = sum(
                np.exp(st["log_weights"][c, m])
                * multivariate_normal(st["means"][c, m], cov[m]).pdf(z)
                for m in comps
            )
            assert cost[c, j] == pytest.approx(-np.log(dens), rel=1e-8)


def test_bic_picks_between_one_and_max(fitted: GMM) -> None:
    assert np.all((fitted.n_components >= 1) & (fitted.n_components <= 3))


def test_classifies_and_round_trips(fitted: GMM, data, tmp_path) -> None:
    q = GMM.load(fitted.save(tmp_path / "gmm"))
    correct = 0
    for traj in data[1]:
        for p in (fitted, q):
            p.reset(data[1].layout, start=traj.start)
        for f in frames_of(traj):
            a, b = fitted.update(f), q.update(f)
            assert np.array_equal(a.probs, b.probs)
        correct += a.top == traj.target
    assert correct / len(data[1]) > 0.8


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="features"):
        GMM(features="x")
    with pytest.raises(ValueError, match="per motion class"):
        GMM().fit(toy_dataset("grid_2x2", n_per_class=1))


def test_pooled_gmm_leaves_classes_without_reaches_out():
    from human_models.synthesis import synthesize

    ds = synthesize("grid_2x2", n_per_class=3, sensor="vicon120", seed=1)
    train = ds.subset([i for i, tr in enumerate(ds) if tr.target != 3][:7])  # one target unseen
    with pytest.raises(ValueError, match="small_classes='pool'"):
        GMM(max_components=1).fit(train)
    g = GMM(max_components=1, small_classes="pool").fit(train)
    g.reset(ds.layout)
    for fr in frames_of(ds[0]):
        belief = g.update(fr)
    belief.validate(4)
    assert belief.probs[3] == 0.0  # never predicted: no training reach
    with pytest.raises(ValueError, match="pool"):
        GMM(small_classes="bogus")
