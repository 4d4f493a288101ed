"""Every registered predictor follows the contract (DESIGN.md): fit/reset/update on small data,
valid beliefs on every frame (dropouts included), checkpoints, layout mismatch, and the bounds:
the oracle scores 100 %, random scores chance.

A predictor may declare a small, fast configuration for this test with a classmethod
``tiny_config() -> dict`` (default: its defaults).
"""

from __future__ import annotations

import numpy as np
import pytest
from _toy import toy_dataset

import baselines
import baselines.gmm
import baselines.pft
import baselines.reference  # noqa: F401  (registration)
from baselines.base import Frame, available, frames_of, make, registry
from human_models import get_layout
from leaderboard.offline import evaluate_offline

NAMES = available()


def _make(name: str):
    cls = registry()[name]
    return make(name, **getattr(cls, "tiny_config", dict)())


@pytest.fixture(scope="module")
def data():
    """Small synthesized data with skeletons (forecasters need joints), 30 Hz to stay fast."""
    try:
        from human_models.synthesis import synthesize
    except ImportError:  # before the synthesis module existed
        ds = toy_dataset("grid_2x2", n_per_class=5, seed=7)
    else:
        ds = synthesize("grid_2x2", n_per_class=5, subjects=2, seed=7, rate_hz=30.0)
    return ds.split("random", n_train_per_class=3, seed=0)


def _dropout(f: Frame) -> Frame:
    """A sensor dropout: every observed quantity NaN."""

    def nan(a):
        return None if a is None else np.full_like(a, np.nan)

    return Frame(t=f.t, hand=np.full(3, np.nan), joints=nan(f.joints), arm_angles=nan(f.arm_angles))


def test_registry_has_the_classical_predictors() -> None:
    for name in ("pft", "gmm", "constant_velocity", "nearest_direction", "random", "oracle"):
        assert name in NAMES


@pytest.mark.parametrize("name", NAMES)
def test_contract(name: str, data, tmp_path) -> None:
    train, test = data
    p = _make(name)
    assert p.fit(train) is p
    res = evaluate_offline(p, test)  # validates every belief
    assert res.n_reaches == len(test)
    # dropouts: a NaN frame gives a valid belief
    traj = test[0]
    p.reset(test.layout, start=traj.start)
    if getattr(p, "uses_label", False):
        p.set_label(traj.target)
    frames = frames_of(traj)
    for i, f in enumerate(frames):
        b = p.update(_dropout(f) if i == 3 else f)
        b.validate(test.layout.n_targets)
    # checkpoint round trip gives the same beliefs
    q = type(p).load(p.save(tmp_path / name))
    for pred in (p, q):
        pred.reset(test.layout, start=traj.start)
        if getattr(pred, "uses_label", False):
            pred.set_label(traj.target)
    for f in frames[:15]:
        assert np.allclose(p.update(f).probs, q.update(f).probs, atol=1e-6)
    # unknown options and a layout mismatch are errors
    with pytest.raises(ValueError):
        make(name, no_such_option=1)
    with pytest.raises(ValueError, match="layout"):
        p.reset(get_layout("hint_grid"))


def test_oracle_scores_100_and_random_scores_chance(data) -> None:
    train, test = data
    o = evaluate_offline(_make("oracle").fit(train), test)
    assert o.m1 == 100.0 and o.m2 == 100.0 and np.all(o.curve_time == 1.0)
    r = evaluate_offline(_make("random").fit(train), test)
    assert r.m2 == pytest.approx(100.0 / 4) and r.nll.mean() == pytest.approx(np.log(4))
