"""Reference predictors: kinematic answers on straight reaches, chance, the oracle hook."""

from __future__ import annotations

import numpy as np
import pytest

from baselines.base import Frame, frames_of
from baselines.reference import ConstantVelocity, NearestDirection, Oracle, RandomPredictor
from human_models import ReachTrajectory, get_layout


def _straight(layout, target: int, n: int = 30) -> ReachTrajectory:
    s = layout.starts[0]
    g = layout.targets[target]
    tau = np.linspace(0, 1, n)[:, None]
    return ReachTrajectory(
        t=np.linspace(0, 1, n), hand=s + tau * (g - s), target=target, start=0, layout=layout.name
    )


@pytest.mark.parametrize("cls", [ConstantVelocity, NearestDirection])
def test_kinematic_predictors_pick_the_target_of_a_straight_reach(cls) -> None:
    layout = get_layout("grid_3x3")
    p = cls()  # needs no fit
    for k in range(layout.n_targets):
        p.reset(layout)
        beliefs = [p.update(f) for f in frames_of(_straight(layout, k))[:10]]
        assert beliefs[0].probs == pytest.approx(np.full(9, 1 / 9))
        assert beliefs[-1].top == k


def test_kinematic_predictors_skip_nan_and_keep_prior() -> None:
    layout = get_layout("sort_bins")
    prior = np.array([0.1, 0.2, 0.3, 0.4])
    for p in (ConstantVelocity(), NearestDirection()):
        p.reset(layout, prior=prior)
        b = p.update(Frame(t=0.0, hand=np.full(3, np.nan)))
        assert np.allclose(b.probs, prior)


def test_random_is_uniform() -> None:
    p = RandomPredictor()
    p.reset(get_layout("hint_grid"))
    assert np.allclose(p.update(Frame(0.0, np.zeros(3))).probs, 1 / 176)


def test_oracle_needs_the_hook() -> None:
    layout = get_layout("sort_bins")
    p = Oracle(confidence=0.7)
    assert Oracle.uses_label
    p.reset(layout)
    with pytest.raises(RuntimeError, match="set_label"):
        p.update(Frame(0.0, np.zeros(3)))
    p.set_label(2)
    b = p.update(Frame(0.0, np.zeros(3)))
    assert b.top == 2 and b.probs[2] == pytest.approx(0.7) and b.probs.sum() == pytest.approx(1)
    p.reset(layout)  # the label does not leak into the next reach
    with pytest.raises(RuntimeError):
        p.update(Frame(0.0, np.zeros(3)))
    with pytest.raises(ValueError):
        p.set_label(4)
    with pytest.raises(ValueError, match="confidence"):
        Oracle(confidence=0.0)
