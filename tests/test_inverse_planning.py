"""Inverse planning (`baselines.inverse_planning`): the minimum-jerk cost against an independent
computation, the posterior's limiting cases, invariance, the fitted rationality, checkpoints."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.integrate import quad

from baselines import make
from baselines.base import Frame, frames_of
from baselines.inverse_planning import (
    HandFilter,
    InversePlanning,
    cheapest,
    fit_params,
    jerk_terms,
)
from human_models import ReachTrajectory, get_layout
from human_models.synthesis import synthesize


@pytest.fixture(scope="module")
def fitted() -> tuple[InversePlanning, object]:
    data = synthesize("sort_bins", n_per_class=3, subjects=3, sensor="vicon120", seed=3)
    return make("inverse_planning", preset="tiny").fit(data), data


def _quintic_by_solve(p, v, a, g, T):
    """The quintic's coefficients from the six boundary conditions (numpy's solver)."""
    rows = [
        [1, 0, 0, 0, 0, 0],
        [0, 1, 0, 0, 0, 0],
        [0, 0, 2, 0, 0, 0],
        [1, T, T**2, T**3, T**4, T**5],
        [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
        [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3],
    ]
    return np.linalg.solve(np.array(rows, dtype=float), [p, v, a, g, 0.0, 0.0])


@pytest.mark.parametrize("p,v,a,g,T", [(0.1, 0.4, -1.0, 0.6, 0.8), (0.0, -0.2, 2.0, 0.3, 0.25)])
def test_jerk_cost_matches_an_integrated_quintic(p, v, a, g, T) -> None:
    c = _quintic_by_solve(p, v, a, g, T)
    jerk = np.polynomial.Polynomial(c).deriv(3)
    integral, _ = quad(lambda t: jerk(t) ** 2, 0.0, T)
    # one axis moving (x), the others at rest at the goal: their terms are zero
    state = np.zeros((3, 3))
    state[0] = (p, v, a)
    goal = np.array([[g, 0.0, 0.0]])
    rho = 0.0
    cost = cheapest(jerk_terms(state, goal), np.array([T]), rho, np.ones(3))
    assert cost[0] == pytest.approx(integral, rel=1e-9)


def test_rest_to_rest_optimum_is_the_closed_form() -> None:
    # 720 D²/T⁵ + ρT is smallest at T* = (3600 D²/ρ)^{1/6}
    d, rho = 0.5, 900.0
    grid = np.geomspace(0.05, 4.0, 4000)
    state = np.zeros((3, 3))
    goal = np.array([[d, 0.0, 0.0]])
    v = cheapest(jerk_terms(state, goal), grid, rho, np.ones(3))
    t_star = (3600.0 * d**2 / rho) ** (1 / 6)
    assert v[0] == pytest.approx(720 * d**2 / t_star**5 + rho * t_star, rel=1e-5)


def test_motionless_hand_gives_the_prior(fitted) -> None:
    pred, data = fitted
    layout = data.layout
    rest = layout.starts[0]
    for prior in (None, np.array([0.1, 0.2, 0.3, 0.4])):
        pred.reset(layout, prior=prior)
        for i in range(40):
            b = pred.update(Frame(t=i / 120, hand=rest.copy()))
        want = np.full(4, 0.25) if prior is None else prior
        np.testing.assert_allclose(b.probs, want, atol=1e-12)


def test_straight_reach_converges_to_its_target(fitted) -> None:
    pred, _ = fitted
    layout = get_layout("sort_bins")
    for target in range(layout.n_targets):
        t = np.arange(0, 1.2, 1 / 120)
        s = (t / t[-1])[:, None]
        p0, p1 = layout.starts[1], layout.targets[target]
        hand = p0 + (10 * s**3 - 15 * s**4 + 6 * s**5) * (p1 - p0)
        pred.reset(layout)
        probs = [pred.update(f).probs for f in frames_of(ReachTrajectory(t, hand, target))]
        top = np.array([p[target] for p in probs])
        assert np.argmax(probs[-1]) == target
        assert top[-1] > 0.9 and np.argmax(probs[len(probs) // 2]) == target
        assert top[len(top) // 2] > top[len(top) // 8] > top[0]


def test_translating_scene_and_person_changes_nothing(fitted) -> None:
    pred, data = fitted
    shift = np.array([0.7, -1.3, 0.25])
    layout = data.layout
    moved = dataclasses.replace(
        layout,
        targets=layout.targets + shift,
        starts=layout.starts + shift,
        human_bases=layout.human_bases + shift,
    )
    twin = InversePlanning(pred.config)
    twin.restore(pred.get_state(), moved)
    for traj in list(data)[:4]:
        pred.reset(layout)
        twin.reset(moved)
        for f in frames_of(traj):
            a = pred.update(f).probs
            b = twin.update(dataclasses.replace(f, hand=f.hand + shift)).probs
            np.testing.assert_allclose(a, b, atol=1e-9)


def test_dropouts_are_predicted_through(fitted) -> None:
    pred, data = fitted
    traj = data[0]
    hand = traj.hand.copy()
    hand[5:15] = np.nan
    pred.reset(data.layout)
    probs = [pred.update(f).probs for f in frames_of(traj.replace(hand=hand))]
    assert all(np.all(np.isfinite(p)) and abs(p.sum() - 1) < 1e-9 for p in probs)
    assert np.argmax(probs[-1]) == traj.target


def test_filter_recovers_the_velocity_of_noisy_constant_acceleration() -> None:
    rng = np.random.default_rng(0)
    f = HandFilter(q=1.0, r=0.002)
    t = np.arange(0, 2.0, 1 / 60)
    pos = 0.2 * t[:, None] * np.array([1.0, -0.5, 0.1]) + 0.5 * 0.3 * t[:, None] ** 2
    for ti, z in zip(t, pos + rng.normal(0, 0.002, pos.shape), strict=True):
        x = f.step(float(ti), z)
    np.testing.assert_allclose(x[:, 1], np.array([0.2, -0.1, 0.02]) + 0.3 * t[-1], atol=0.03)


def test_fitted_rationality_is_the_likelihood_optimum(fitted) -> None:
    # the fitted β is a (local) maximum of the training likelihood: scaling it either way is worse
    from baselines.inverse_planning import _Params, _rest, _training_frames, costs, log_posterior
    from baselines.inverse_planning import values as vals

    pred, data = fitted
    cfg, prm = pred.config, pred.params
    states, starts, y = _training_frames(cfg, data, prm.q, prm.r)
    goals = data.layout.targets

    def nll(beta: float) -> float:
        p = _Params(beta, prm.rho, prm.w_z, prm.q, prm.r)
        lp = log_posterior(
            p,
            vals(cfg, p, costs(cfg, states, goals)),
            vals(cfg, p, costs(cfg, _rest(starts), goals)),
        )
        lp = lp - lp.max(axis=1, keepdims=True)
        return float(np.mean(np.log(np.exp(lp).sum(axis=1)) - lp[np.arange(len(y)), y]))

    best = nll(prm.beta)
    assert best < nll(prm.beta * 3) and best < nll(prm.beta / 3)
    assert fit_params(dataclasses.replace(cfg, fit_params=False), data).beta == cfg.beta


def test_checkpoint_round_trip_gives_identical_beliefs(fitted, tmp_path) -> None:
    pred, data = fitted
    loaded = InversePlanning.load(pred.save(tmp_path / "ip.npz"))
    traj = data[1]
    pred.reset(data.layout)
    loaded.reset(data.layout)
    for f in frames_of(traj):
        np.testing.assert_array_equal(pred.update(f).probs, loaded.update(f).probs)


def test_bad_options_name_the_problem() -> None:
    with pytest.raises(ValueError, match="cost must be"):
        make("inverse_planning", cost="euclid")
    with pytest.raises(ValueError, match="filter must be"):
        make("inverse_planning", filter="median")
