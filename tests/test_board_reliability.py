"""Reliability diagrams and ECE: the bins agree with sklearn's ``calibration_curve``, a
calibrated belief has ECE ≈ 0 and an over-confident one does not, the record carries the
diagram and an older record without it still renders ("–")."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest
from _toy import toy_dataset
from sklearn.calibration import calibration_curve

from baselines.base import Belief, Frame, Predictor, PredictorConfig
from leaderboard.protocol.offline import OfflineResult, evaluate_offline, tie_correct
from leaderboard.protocol.reliability import RELIABILITY_BINS, Reliability, reliability_sums


def _calibrated_frames(n: int, k: int, seed: int, sharpen: float = 1.0):
    """(n, k) beliefs and true targets drawn from the beliefs themselves (a calibrated
    predictor); `sharpen` > 1 makes the reported belief over-confident."""
    rng = np.random.default_rng(seed)
    true_p = rng.dirichlet(np.full(k, 0.6), size=n)
    targets = np.array([rng.choice(k, p=p) for p in true_p])
    shown = true_p**sharpen
    return shown / shown.sum(axis=1, keepdims=True), targets


def test_bins_agree_with_sklearn_calibration_curve() -> None:
    probs, targets = _calibrated_frames(4000, 4, seed=1)
    conf = probs.max(axis=1)
    correct = np.array([tie_correct(p, t) for p, t in zip(probs, targets, strict=True)])
    count, conf_sum, corr_sum = reliability_sums(conf, correct)
    rel = Reliability.of(count, conf_sum, corr_sum)
    prob_true, prob_pred = calibration_curve(
        correct, conf, n_bins=RELIABILITY_BINS, strategy="uniform"
    )
    filled = np.array(rel.count) > 0
    np.testing.assert_allclose(np.array(rel.accuracy)[filled], prob_true, rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.array(rel.confidence)[filled], prob_pred, rtol=0, atol=1e-12)
    hist, _ = np.histogram(conf, bins=np.linspace(0, 1, RELIABILITY_BINS + 1))
    assert rel.n_frames == conf.size and sum(hist) == conf.size
    assert not filled[: int(RELIABILITY_BINS / 4) - 1].any()  # top of 4 targets is ≥ 0.25
    # a confidence exactly on an edge belongs to the lower bin, as in calibration_curve
    on_edge = reliability_sums([0.3, 0.5, 1.0], [1.0, 0.0, 1.0])[0]
    assert on_edge[2] == on_edge[4] == on_edge[9] == 1 and on_edge.sum() == 3


def test_ece_of_a_calibrated_belief_is_near_zero_and_not_of_an_overconfident_one() -> None:
    def ece(sharpen: float) -> float:
        probs, targets = _calibrated_frames(20000, 3, seed=2, sharpen=sharpen)
        correct = [tie_correct(p, t) for p, t in zip(probs, targets, strict=True)]
        return Reliability.of(*reliability_sums(probs.max(axis=1), correct)).ece

    assert ece(1.0) < 0.015
    assert ece(3.0) > 0.1
    # an always-sure, always-right belief is calibrated exactly
    assert Reliability.of(*reliability_sums(np.ones(5), np.ones(5))).ece == 0.0


def test_reaches_pool_exactly_and_the_block_round_trips() -> None:
    rng = np.random.default_rng(3)
    parts = [reliability_sums(rng.uniform(0.3, 1, 50), rng.integers(0, 2, 50)) for _ in range(4)]
    per_reach = [np.stack([p[i] for p in parts]) for i in range(3)]  # (N, B) each
    pooled = [sum(p[i] for p in parts) for i in range(3)]
    rel, ref = Reliability.of(*per_reach), Reliability.of(*pooled)
    assert rel.count == ref.count and rel.ece == pytest.approx(ref.ece, rel=1e-12)
    np.testing.assert_allclose(rel.confidence, ref.confidence, rtol=1e-12)  # NaN alike
    from human_models.fileio import to_jsonable

    block = to_jsonable(rel.as_dict())
    back = Reliability.from_dict(block)
    assert back.count == rel.count and back.ece == rel.ece
    np.testing.assert_array_equal(back.accuracy, rel.accuracy)  # NaN (empty bins) included


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (([0.5, 1.2], [1, 0]), "must lie in"),
        (([0.5], [1, 0]), "1 confidences for 2"),
    ],
)
def test_bad_sums_name_the_problem(args, match) -> None:
    with pytest.raises(ValueError, match=match):
        reliability_sums(*args)
    with pytest.raises(ValueError, match="no frame"):
        Reliability.of(np.zeros(10), np.zeros(10), np.zeros(10))
    with pytest.raises(ValueError, match="shapes"):
        Reliability.of(np.ones(10), np.ones(9), np.ones(10))
    with pytest.raises(ValueError, match="lacks ece"):
        Reliability.from_dict({"edges": [], "count": [], "confidence": [], "accuracy": []})


class Confident(Predictor):
    """Puts `p` on the true target (label through the oracle hook) and the rest evenly: every
    frame has confidence `p` and is correct."""

    name: ClassVar[str] = ""
    uses_label: ClassVar[bool] = True
    requires_fit: ClassVar[bool] = False

    def __init__(self, p: float) -> None:
        super().__init__(PredictorConfig())
        self.p = p

    def _fit(self, dataset) -> None:
        pass

    def _update(self, frame: Frame) -> Belief:
        k = self.layout.n_targets
        probs = np.full(k, (1 - self.p) / (k - 1))
        probs[self.label] = self.p
        return Belief(probs)


def test_evaluate_offline_stores_per_reach_reliability_sums() -> None:
    ds = toy_dataset("grid_2x2", n_per_class=1, seed=5)
    res = evaluate_offline(Confident(0.62), ds)
    assert res.rel_count is not None and res.rel_count.shape == (len(ds), RELIABILITY_BINS)
    frames = [len(tr.t) for tr in ds]
    np.testing.assert_array_equal(res.rel_count.sum(axis=1), frames)
    np.testing.assert_array_equal(res.rel_count[:, 6], frames)  # 0.62 lies in (0.6, 0.7]
    rel = res.reliability()
    assert rel is not None and rel.accuracy[6] == 1.0
    assert rel.ece == pytest.approx(1 - 0.62)
    both = OfflineResult.concatenate([res, res])
    assert both.rel_count.shape == (2 * len(ds), RELIABILITY_BINS)


def test_record_carries_the_diagram_of_the_primary_reaches() -> None:
    """The uniform `random` belief and the `oracle` are calibrated exactly (ECE 0): every frame
    of `random` in the bin of 1/K at accuracy 1/K, every frame of `oracle` in the top bin."""
    import importlib.util
    from pathlib import Path

    from leaderboard.execution.entries import builtin_entries
    from leaderboard.execution.runner import run_suite

    fix = Path(__file__).parent / "fixtures" / "bad_predictors.py"
    spec = importlib.util.spec_from_file_location("bad_predictors_rel", fix)
    bad = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bad)  # type: ignore[union-attr]
    recs = run_suite(
        builtin_entries(["random", "oracle"]), bad.tiny_suite(), progress=False, online=False
    )
    for rec in recs:
        for block in rec["tasks"].values():
            rel = Reliability.from_dict(block["reliability"])
            k = block["n_targets"]
            assert rel.ece == 0.0 and rel.n_frames > block["n_reaches"]
            full = int(np.argmax(rel.count))
            assert rel.count[full] == rel.n_frames
            if rec["name"] == "random":
                assert rel.edges[full] < 1 / k <= rel.edges[full + 1]
                assert rel.accuracy[full] == pytest.approx(1 / k)
            else:
                assert full == RELIABILITY_BINS - 1 and rel.accuracy[full] == 1.0
