"""Offline evaluation: metric definitions on hand-made beliefs, error messages, priors, RRSV."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest
from _toy import toy_dataset

from baselines.base import Belief, Frame, Predictor, PredictorConfig
from baselines.reference import Oracle, RandomPredictor
from leaderboard.protocol.offline import OfflineResult, PredictorError, evaluate_offline
from leaderboard.protocol.surface import performance_surface
from leaderboard.publish.plots import plot_offline, plot_surface


class Scripted(Predictor):
    """Wrong until `switch` of the reach (by time), then right — reads the label via the
    oracle hook so the expected metrics are known exactly."""

    name: ClassVar[str] = ""
    uses_label: ClassVar[bool] = True
    requires_fit: ClassVar[bool] = False

    def __init__(self, switch: float = 0.5, bad: str = "") -> None:
        super().__init__(PredictorConfig())
        self.switch, self.bad = switch, bad

    def _fit(self, dataset) -> None:
        pass

    def _update(self, frame: Frame) -> Belief:
        k = self.layout.n_targets
        if self.bad == "nan":
            return Belief(np.full(k, np.nan))
        if self.bad == "length":
            return Belief(np.full(k + 1, 1 / (k + 1)))
        if self.bad == "raise":
            raise ZeroDivisionError("boom")
        p = np.zeros(k)
        p[self.label if frame.t >= self.switch * self.duration else (self.label + 1) % k] = 1.0
        return Belief(p)


@pytest.fixture(scope="module")
def test_set():
    return toy_dataset("grid_2x2", n_per_class=2, seed=4)


def _scripted(ds, switch=0.5, **kw):
    return Scripted(switch, **kw)


def test_metrics_of_a_known_switch(test_set) -> None:
    p = _scripted(test_set)
    # the scripted predictor needs each reach's duration: evaluate reach by reach
    results = []
    for i in range(len(test_set)):
        p.duration = test_set[i].duration_s
        results.append(evaluate_offline(p, test_set.subset([i])))
    r = OfflineResult.concatenate(results)
    assert r.m1 == 100.0
    assert r.m4[0.2] == 0.0 and r.m4[0.4] == 0.0 and r.m4[0.6] == 100.0 and r.m4[0.8] == 100.0
    assert 40.0 < r.m2 < 60.0
    c = r.curve("time")
    assert np.all(c[r.grid < 0.49] == 0.0) and np.all(c[r.grid > 0.51] == 1.0)
    assert r.curve_distance.shape == r.curve_time.shape
    # distance progress is monotone: curve by distance is a step function too
    assert np.all(np.diff(r.curve_distance, axis=1) >= 0)
    assert np.all(r.nll >= 0) and np.all(r.brier <= 2.0)
    s = r.summary()
    assert s["n_reaches"] == len(test_set) and set(s["M3_ms"]) == {"mean", "median", "p99"}


@pytest.mark.parametrize(
    ("bad", "match", "cause"),
    [
        ("nan", "NaN", "invalid_belief"),
        ("length", "shape", "invalid_belief"),
        ("raise", "boom", "update"),
    ],
)
def test_misbehaving_predictor_is_named(test_set, bad: str, match: str, cause: str) -> None:
    p = _scripted(test_set, bad=bad)
    p.duration = 1.0
    with pytest.raises(PredictorError, match=match) as ei:
        evaluate_offline(p, test_set)
    assert "Scripted" in str(ei.value) and "reach 0" in str(ei.value)
    assert ei.value.cause == cause  # the failure kind is set where it is raised


def test_priors_and_tie_aware_accuracy(test_set) -> None:
    k = test_set.layout.n_targets
    r = evaluate_offline(RandomPredictor(), test_set)
    assert r.m2 == pytest.approx(100 / k) and r.brier.mean() == pytest.approx(1 - 1 / k)
    pri = [np.eye(k)[t] * 0.9 + 0.1 / k for t in test_set.targets]
    r = evaluate_offline(RandomPredictor(), test_set, priors=pri)
    assert r.m1 == 100.0
    with pytest.raises(ValueError, match="priors"):
        evaluate_offline(RandomPredictor(), test_set, priors=pri[:1])
    r = evaluate_offline(RandomPredictor(), test_set, priors=lambda i, tr: np.eye(k)[0] + 0.01)
    assert r.m1 == pytest.approx(100 * np.mean(test_set.targets == 0))


def test_performance_surface_and_plots(tmp_path) -> None:
    ds = toy_dataset("grid_2x2", n_per_class=5, seed=9)
    surf = performance_surface(Oracle, ds, train_sizes=[2, 3], n_libraries=2, n_test_per_class=2)
    assert surf.accuracy.shape == (2, surf.grid.size) and np.all(surf.accuracy == 1.0)
    assert surf.per_library.shape == (2, 2, surf.grid.size)
    assert surf.results[0].n_reaches == 2 * 4 * 2
    assert np.allclose(surf.at(1 / 3), 100.0)
    paths = plot_offline({"oracle": surf.results[0]}, tmp_path)
    paths.append(plot_surface(surf, tmp_path / "surface.png"))
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
