"""Tests of MEDIRL (`baselines.medirl`) and its re-tracking module (`baselines.retracking`)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch

from baselines.base import Frame, frames_of
from baselines.medirl import (
    ACTIONS,
    Grid,
    MedirlConfig,
    MedirlPredictor,
    distance_fraction,
    expected_svf,
    forecast_dtw_cost,
    soft_policy,
    soft_value_iteration,
    svf_steps,
)
from baselines.retracking import (
    KinematicsWindow,
    NumpyLstm,
    Retracker,
    build_lstm_net,
    extrapolation_weights,
    lstm_inputs,
    lstm_weights,
    train_lstm,
)
from human_models.data import ReachDataset, ReachTrajectory
from human_models.layouts import get_layout

torch.set_num_threads(1)
LAYOUT = get_layout("handover")
RATE = 30.0


def min_jerk(p0: np.ndarray, p1: np.ndarray, n: int, bow_m: float = 0.0) -> np.ndarray:
    """(n, 3) min-jerk path from p0 to p1, bowed sideways by `bow_m` at mid-way."""
    s = np.linspace(0.0, 1.0, n)
    tau = 10 * s**3 - 15 * s**4 + 6 * s**5
    path = p0 + tau[:, None] * (p1 - p0)
    d = (p1 - p0)[:2]
    side = np.array([-d[1], d[0], 0.0]) / np.linalg.norm(d)
    return path + bow_m * np.sin(np.pi * tau)[:, None] * side


def hand_made_dataset(n_per_goal: int = 6, seed: int = 0) -> ReachDataset:
    """Straight and slightly curved min-jerk reaches from the layout's start to its 4 bowls;
    durations grow with distance (Fitts-like), 30 Hz."""
    rng = np.random.default_rng(seed)
    trajs = []
    for k in range(LAYOUT.n_targets):
        for r in range(n_per_goal):
            p0 = LAYOUT.starts[0] + np.append(rng.normal(0, 0.01, 2), 0.0)
            p1 = LAYOUT.targets[k] + np.append(rng.normal(0, 0.01, 2), 0.0)
            dist = float(np.linalg.norm(p1 - p0))
            n = round((0.4 + 0.9 * dist) * RATE * rng.uniform(0.95, 1.05))
            hand = min_jerk(p0, p1, n, bow_m=rng.normal(0.0, 0.015))
            trajs.append(
                ReachTrajectory(
                    t=np.arange(n) / RATE,
                    hand=hand,
                    target=k,
                    start=0,
                    subject=f"s{r % 3}",
                    layout="handover",
                    meta={"rate_hz": RATE},
                )
            )
    return ReachDataset(trajs, LAYOUT)


SMALL = {
    "grid_size": 12,
    "hidden": (32, 32),
    "irl_iterations": 25,
    "lr": 1e-2,
    "lstm_hidden": 16,
    "lstm_encoder": 8,
    "lstm_epochs": 20,
    "kin_window": 5,
    "progress": False,
}


@pytest.fixture(scope="module")
def dataset() -> ReachDataset:
    return hand_made_dataset()


@pytest.fixture(scope="module")
def fitted(dataset: ReachDataset) -> MedirlPredictor:
    return MedirlPredictor(**SMALL).fit(dataset)


# -- soft value iteration and state visitation ----------------------------------------------


def brute_force_values(
    reward: np.ndarray, succ: np.ndarray, goal: np.ndarray, horizon: int
) -> np.ndarray:
    """log Σ over every action sequence of <= horizon steps that ends at its first goal cell of
    exp(sum of rewards of the entered cells), by explicit enumeration."""
    out = np.full(len(reward), -np.inf)
    for s0 in range(len(reward)):
        if goal[s0]:
            out[s0] = 0.0
            continue
        totals = []
        for n in range(1, horizon + 1):
            for seq in itertools.product(range(succ.shape[1]), repeat=n):
                s, total, ok = s0, 0.0, True
                for i, a in enumerate(seq):
                    s = succ[s, a]
                    if s < 0 or (goal[s] and i < n - 1):
                        ok = False  # left the grid, or reached the goal earlier
                        break
                    total += reward[s]
                if ok and goal[s]:
                    totals.append(total)
        if totals:
            out[s0] = np.logaddexp.reduce(totals)
    return out


def random_mdp(
    n: int, seed: int, reward_range: tuple[float, float], goals: list[int]
) -> tuple[Grid, np.ndarray, np.ndarray, np.ndarray]:
    """An n × n grid over the unit square's corner, its successors, uniform random negative
    rewards in -`reward_range` and the goal cells `goals`."""
    grid = Grid((0.0, 0.0), (0.1 * n, 0.1 * n), n)
    reward = -np.random.default_rng(seed).uniform(*reward_range, grid.n_states)
    goal = np.zeros(grid.n_states, dtype=bool)
    goal[goals] = True
    return grid, grid.successors(), reward, goal


def test_soft_value_iteration_matches_brute_force_on_3x3() -> None:
    _, succ, reward, goal = random_mdp(3, 3, (0.2, 2.0), [2 * 3 + 1])  # top row, middle
    for horizon in (2, 4, 6):
        v = soft_value_iteration(reward, succ, goal, horizon, tol=0.0)
        ref = brute_force_values(reward, succ, goal, horizon)
        assert np.array_equal(np.isfinite(v), np.isfinite(ref))
        np.testing.assert_allclose(v[np.isfinite(v)], ref[np.isfinite(ref)], rtol=0, atol=1e-12)
    # forward-only: the bottom-left cell reaches the goal, a top-row neighbour too (lateral)
    assert np.isfinite(v[0]) and np.isfinite(v[2 * 3 + 0])


def test_successors_are_the_five_forward_actions() -> None:
    grid = Grid((0.0, 0.0), (1.0, 1.0), 4)
    succ = grid.successors()
    s = 1 * 4 + 1  # row 1, column 1
    expected = [(1 + di) * 4 + (1 + dj) for _, di, dj in ACTIONS]
    assert succ[s].tolist() == expected
    assert np.all(succ[12:, [0, 3, 4]] == -1)  # top row: no forward move
    assert succ[0, 2] == -1 and succ[0, 4] == -1  # right edge


def test_policy_rows_sum_to_one_and_svf_conserves_mass() -> None:
    grid, succ, reward, goal = random_mdp(6, 0, (0.5, 3.0), [5 * 6 + 2, 5 * 6 + 3])
    v = soft_value_iteration(reward, succ, goal, 20)
    pi = soft_policy(reward, v, succ)
    np.testing.assert_allclose(pi.sum(axis=1), 1.0, atol=1e-12)
    assert np.all(pi[succ < 0] == 0.0)
    start = np.zeros(grid.n_states)
    start[[0, 1, 4]] = [0.5, 0.3, 0.2]
    d = svf_steps(pi, succ, goal, start, 80)
    for t in range(80):
        np.testing.assert_allclose(d[t + 1].sum(), d[t].sum() - d[t][goal].sum(), atol=1e-12)
    np.testing.assert_allclose(expected_svf(pi, succ, goal, start, 80), d.sum(axis=0))
    # all mass ends in the goal (it is reachable from every start cell; lateral loops only delay)
    np.testing.assert_allclose(d[:, goal].sum(), 1.0, atol=1e-4)


def test_eq9_product_of_policy_telescopes() -> None:
    """Π π(a_i | s_i) along a path = exp(Σ_{i≥2} r(s_i) + V(s_m) - V(s_1)) (Eq. 9)."""
    grid = Grid((0.0, 0.0), (1.0, 1.0), 5)
    succ = grid.successors()
    reward = -np.random.default_rng(1).uniform(1.5, 3.0, grid.n_states)
    goal = np.zeros(grid.n_states, dtype=bool)
    goal[4 * 5 + 2] = True
    v = soft_value_iteration(reward, succ, goal, 400, tol=0.0)  # converged
    pi = soft_policy(reward, v, succ)
    path, acts = [0], [3, 0, 1, 3]  # up-left, up, left, up-left
    for a in acts:
        path.append(int(succ[path[-1], a]))
    log_prod = sum(np.log(pi[s, a]) for s, a in zip(path[:-1], acts, strict=True))
    closed = reward[path[1:]].sum() + v[path[-1]] - v[path[0]]
    assert abs(log_prod - closed) < 1e-9


def test_irl_iterations_reduce_svf_mismatch_and_raise_expert_likelihood(
    fitted: MedirlPredictor,
) -> None:
    h = fitted.history
    assert len(h["svf_l1"]) == SMALL["irl_iterations"] + 1
    assert h["svf_l1"][-1] < 0.9 * h["svf_l1"][0]
    assert h["expert_loglik"][-1] > h["expert_loglik"][0]


def test_lstm_training_lowers_the_one_step_error() -> None:
    paths = [min_jerk(LAYOUT.starts[0], LAYOUT.targets[k], n) for k in range(4) for n in (20, 30)]
    _, losses = train_lstm(
        paths, hidden=8, layers=1, encoder=8, epochs=40, lr=1e-2, noise_m=0.0, seed=0
    )
    assert losses[-1] < 0.8 * losses[0]


# -- prediction ----------------------------------------------------------------------------------


def stream(pred: MedirlPredictor, traj: ReachTrajectory, prior=None) -> list:
    pred.reset(LAYOUT, prior=prior)
    return [pred.update(f) for f in frames_of(traj)]


def straight_reach(k: int, n: int = 30) -> ReachTrajectory:
    hand = min_jerk(LAYOUT.starts[0], LAYOUT.targets[k], n)
    return ReachTrajectory(t=np.arange(n) / RATE, hand=hand, target=k, layout="handover")


def test_posterior_favours_the_goal_a_straight_path_heads_to(fitted: MedirlPredictor) -> None:
    # handover bowls: 0 yellow (far, +y), 1 black (near, +y), 2 red (near, -y), 3 green (far, -y).
    # A near bowl lies on the way to the far bowl behind it, so at a near bowl the geometry
    # (Eq. 9 with forward-only motion) cannot rule out the far one; we check what it can:
    # a straight path beats the bowls on the other side, and a far bowl wins outright.
    other_side = {0: (2, 3), 1: (2, 3), 2: (0, 1), 3: (0, 1)}
    for k in range(LAYOUT.n_targets):
        beliefs = stream(fitted, straight_reach(k))
        for b in beliefs:
            b.validate(LAYOUT.n_targets)
        final = beliefs[-1].probs
        assert all(final[k] > final[o] for o in other_side[k]), (k, final)
        if k in (0, 3):
            assert final.argmax() == k, (k, final)
        # the true side gains belief over the reach
        side = [k, *({0: 1, 1: 0, 2: 3, 3: 2}[k],)]
        assert final[side].sum() > beliefs[len(beliefs) // 3].probs[side].sum() - 1e-9


def test_prior_shifts_the_posterior(fitted: MedirlPredictor) -> None:
    traj = straight_reach(1)
    mid = len(traj) // 2
    flat = stream(fitted, traj)[mid].probs
    prior = np.array([0.1, 0.1, 0.1, 0.7])
    tilted = stream(fitted, traj, prior=prior)[mid].probs
    assert tilted[3] > flat[3]
    # Bayes (Eq. 10): the posterior ratio changes exactly by the prior ratio
    np.testing.assert_allclose(
        np.log(tilted / flat) - np.log(tilted[0] / flat[0]), np.log(prior / prior[0]), atol=1e-9
    )


def test_forecast_heads_to_the_predicted_goal(fitted: MedirlPredictor) -> None:
    traj = straight_reach(0)
    beliefs = stream(fitted, traj)
    b = beliefs[len(beliefs) // 2]
    assert b.forecast is not None and b.forecast.ndim == 2 and b.forecast.shape[1] == 3
    assert np.all(np.isfinite(b.forecast))
    np.testing.assert_allclose(b.forecast[-1], LAYOUT.targets[b.top])
    cost = forecast_dtw_cost(b.forecast, traj.hand[len(beliefs) // 2 :])
    assert 0.0 <= cost < 0.1


def test_dtw_cost_known_answers() -> None:
    a = np.column_stack([np.linspace(0, 1, 20), np.zeros(20), np.zeros(20)])
    assert forecast_dtw_cost(a, a) == 0.0
    # a parallel copy 3 cm away: every aligned pair is 3 cm apart
    assert abs(forecast_dtw_cost(a, a + np.array([0.0, 0.03, 0.0])) - 0.03) < 1e-12
    # a time-warped copy costs nothing
    assert forecast_dtw_cost(a, np.repeat(a, 2, axis=0)) == 0.0


def test_distance_fraction() -> None:
    hand = min_jerk(np.zeros(3), np.array([0.4, 0.3, 0.0]), 25)
    f = distance_fraction(hand)
    assert f[0] == 0.0 and f[-1] == 1.0 and np.all(np.diff(f) >= 0)


def test_save_load_gives_identical_beliefs(fitted: MedirlPredictor, tmp_path) -> None:
    path = fitted.save(tmp_path / "medirl.npz")
    loaded = MedirlPredictor.load(path)
    traj = straight_reach(2)
    noisy = traj.replace(hand=traj.hand + np.random.default_rng(0).normal(0, 0.01, (30, 3)))
    for a, b in zip(stream(fitted, noisy), stream(loaded, noisy), strict=True):
        assert np.array_equal(a.probs, b.probs)
        assert np.array_equal(a.forecast, b.forecast)


def test_update_work_does_not_grow_with_frames(fitted: MedirlPredictor) -> None:
    fitted.reset(LAYOUT)
    rng = np.random.default_rng(0)
    sizes = []
    for i in range(400):
        x = 0.45 + 0.4 * (i % 50) / 50
        fitted.update(Frame(t=i / RATE, hand=np.array([x, 0.02 * rng.normal(), 0.75])))
        if i in (20, 399):
            sizes.append(fitted.stream_state_size())
    assert sizes[0] == sizes[1]
    assert len(fitted._kin) <= fitted.config.kin_window


def test_retracking_flag_changes_only_streaming(fitted: MedirlPredictor) -> None:
    off = MedirlPredictor(**{**SMALL, "retracking": False})
    off.restore(fitted.get_state(), fitted.fitted_layout)
    traj = straight_reach(3)
    hand = traj.hand.copy()
    hand[12] = np.nan
    hand[16] += [0.0, 0.25, 0.0]  # spike
    traj = traj.replace(hand=hand)
    on_b = stream(fitted, traj)
    off_b = stream(off, traj)
    assert not np.allclose(on_b[16].probs, off_b[16].probs)
    # without re-tracking the dropout frame leaves the belief as it was
    assert np.array_equal(off_b[12].probs, off_b[11].probs)


def test_offline_retracker_is_the_fitted_one_even_with_streaming_off(
    fitted: MedirlPredictor,
) -> None:
    hand = straight_reach(3).hand.copy()
    hand[12] = np.nan
    hand[16] += [0.0, 0.25, 0.0]  # spike
    on = fitted.retracker().run(hand)
    off = MedirlPredictor(**{**SMALL, "retracking": False})
    off.restore(fitted.get_state(), fitted.fitted_layout)
    np.testing.assert_array_equal(off.retracker().run(hand), on)
    assert np.all(np.isfinite(on))
    assert np.linalg.norm(on[16] - hand[16]) > 0.15  # the spike is rejected
    np.testing.assert_array_equal(fitted.retracker().run(hand), on)  # a fresh state each time


# -- re-tracking -----------------------------------------------------------------------------


def test_numpy_lstm_matches_torch() -> None:
    torch.manual_seed(0)
    net = build_lstm_net(hidden=7, layers=2, encoder=5).double()
    for p in net.parameters():  # non-trivial decoder too
        torch.nn.init.normal_(p, 0.0, 0.3)
    x = np.random.default_rng(0).normal(size=(1, 9, 6))
    ref = net(torch.from_numpy(x)).detach().numpy()[0]
    lstm = NumpyLstm(lstm_weights(net))
    out = np.array([lstm.step(xi) for xi in x[0]])
    np.testing.assert_allclose(out, ref, atol=1e-12)


@pytest.fixture(scope="module")
def retracker_weights() -> dict[str, np.ndarray]:
    paths = [straight_reach(k, n).hand for k in range(4) for n in (25, 30, 35)]
    w, _ = train_lstm(
        paths, hidden=8, layers=1, encoder=8, epochs=5, lr=3e-3, noise_m=0.003, seed=0
    )
    return w


def test_retracking_replaces_dropout_and_spike_and_keeps_clean_frames(
    retracker_weights: dict[str, np.ndarray],
) -> None:
    truth = straight_reach(1, 35).hand
    meas = truth.copy()
    meas[10] = np.nan
    meas[20] = truth[20] + [0.0, 0.0, 0.30]  # a 30 cm spike
    rt = Retracker(retracker_weights, blend=0.5, spike_threshold_m=0.08)
    out = np.full_like(meas, np.nan)
    actions = []
    for i, z in enumerate(meas):
        out[i] = rt.step(z)
        actions.append(rt.last_action)
    assert np.all(np.isfinite(out))
    assert actions[10] == "dropout" and actions[20] == "spike"
    assert np.linalg.norm(out[10] - truth[10]) < 0.02
    assert np.linalg.norm(out[20] - truth[20]) < 0.03
    clean = [i for i in range(len(meas)) if i not in (10, 11, 20, 21)]
    assert np.max(np.linalg.norm(out[clean] - truth[clean], axis=1)) < 0.015


def test_retracking_trusts_the_tracker_after_a_long_dropout(
    retracker_weights: dict[str, np.ndarray],
) -> None:
    """Dropout frames count towards `max_rejections`: after 3 lost frames the next measurement
    is blended in even when it lies beyond the spike threshold from a drifted prediction
    (before, it was rejected as a spike up to 3 more times)."""
    truth = straight_reach(1, 35).hand
    meas = truth.copy()
    meas[12:15] = np.nan
    meas[15:] += [0.0, 0.10, 0.0]  # the tracker comes back 10 cm off the prediction
    rt = Retracker(retracker_weights, blend=0.5, spike_threshold_m=0.08, max_rejections=3)
    actions = []
    for z in meas:
        rt.step(z)
        actions.append(rt.last_action)
    assert actions[12:15] == ["dropout"] * 3
    assert actions[15] == "blend"
    rt = Retracker(retracker_weights, blend=0.5, spike_threshold_m=0.08, max_rejections=3)
    meas[12:15] = truth[12:15]  # no dropout: the same jump is a spike, rejected 3 times
    actions = []
    for z in meas:
        rt.step(z)
        actions.append(rt.last_action)
    assert actions[15:18] == ["spike"] * 3 and actions[18] == "blend"


def test_retracking_off_passes_measurements_through(
    retracker_weights: dict[str, np.ndarray],
) -> None:
    meas = straight_reach(0).hand.copy()
    meas[5] = np.nan
    meas[9] += 0.3
    rt = Retracker(retracker_weights, enabled=False)
    out = rt.run(meas)
    np.testing.assert_array_equal(out, meas)


def test_lstm_inputs_and_kinematics_window() -> None:
    p = np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(lstm_inputs(p, p, p), np.zeros(6))
    kw = KinematicsWindow(6, 0.1)
    t = np.arange(10) * 0.1
    out = None
    for ti in t:  # a cubic is fitted exactly
        out = kw.push(np.array([ti**3, 2 * ti, 0.0]))
    assert out is not None and len(kw) == 6
    v, a, j = out
    np.testing.assert_allclose(v, [3 * t[-1] ** 2, 2.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(a, [6 * t[-1], 0.0, 0.0], atol=1e-8)
    np.testing.assert_allclose(j, [6.0, 0.0, 0.0], atol=1e-6)


# -- config and the contract -----------------------------------------------------------------


def test_config_validation_and_paper_defaults() -> None:
    cfg = MedirlConfig()
    assert cfg.grid_size == 30 and cfg.hidden == (128, 128, 128, 128)
    assert cfg.retracking is True
    with pytest.raises(ValueError, match="online_features"):
        MedirlConfig(online_features="obs")
    with pytest.raises(ValueError, match="unknown option"):
        MedirlPredictor(grid=30)
    with pytest.raises(ValueError, match="blend"):
        MedirlConfig(blend=0.0)


def test_tiny_preset_fits_and_streams_valid_beliefs(dataset: ReachDataset) -> None:
    pred = MedirlPredictor.from_preset("tiny").fit(dataset[::3])
    for traj in dataset[::7]:
        for b in stream(pred, traj):
            b.validate(LAYOUT.n_targets)


# -- grid placement, forward projection, absorbing goals, extrapolation base ------------------


def test_reach_grid_holds_every_training_frame_with_square_cells(
    fitted: MedirlPredictor, dataset: ReachDataset
) -> None:
    f = fitted.fitted_state
    grid = fitted.grid
    np.testing.assert_allclose(grid.cell_m[0], grid.cell_m[1], rtol=1e-12)
    assert grid.n == SMALL["grid_size"]
    for tr in dataset:
        inside = np.mean([grid.contains(q) for q in tr.hand])
        assert inside > 0.9, "training frames lie outside the grid"
    # the handover start (x = 0.28 m) is outside the paper's workspace but inside this grid
    assert LAYOUT.starts[0][0] < LAYOUT.workspace_low[0]
    assert grid.contains(LAYOUT.starts[0])
    assert f["grid_low"][0] < LAYOUT.starts[0][0]


def test_workspace_grid_region_is_the_layout_workspace(dataset: ReachDataset) -> None:
    pred = MedirlPredictor.from_preset("tiny", grid_region="workspace")
    pred.fit(dataset[::4])
    np.testing.assert_allclose(pred.fitted_state["grid_low"], LAYOUT.workspace_low[:2])
    np.testing.assert_allclose(pred.fitted_state["grid_high"], LAYOUT.workspace_high[:2])
    with pytest.raises(ValueError, match="grid_region"):
        MedirlConfig(grid_region="table")


def test_belief_moves_from_the_first_frames(fitted: MedirlPredictor) -> None:
    """With the grid over the reaches, the start cell is a state: the belief leaves the prior
    within the first third of a reach (it used to stay uniform until x = 0.40 m)."""
    beliefs = stream(fitted, straight_reach(0, 30))
    assert fitted.cell is not None
    assert np.ptp(beliefs[9].probs) > 1e-3


def test_forward_cell_never_steps_back_and_keeps_the_column() -> None:
    grid = Grid((0.0, 0.0), (1.0, 1.0), 10)
    assert grid.forward_cell(3 * 10 + 4, None) == 34
    assert grid.forward_cell(2 * 10 + 6, 3 * 10 + 4) == 3 * 10 + 6  # behind: row kept
    assert grid.forward_cell(5 * 10 + 1, 3 * 10 + 4) == 51  # ahead: unchanged
    rng = np.random.default_rng(0)
    xy = np.cumsum(rng.normal([0.02, 0.0], 0.03, (60, 2)), axis=0) % 1.0
    cells = grid.path_cells(xy, forward=True)
    rows = cells // 10
    assert np.all(np.diff(rows) >= 0)
    succ = grid.successors()
    # every step is one of the five actions
    assert all(int(b) in succ[int(a)] for a, b in itertools.pairwise(cells))


def test_goal_is_absorbing_in_prediction(fitted: MedirlPredictor) -> None:
    """Once the hand is in a bowl, frames of it settling there change nothing for that goal:
    its Eq. 9 log-likelihood is frozen (V_G = 0 there) while the other goals' keep moving."""
    traj = straight_reach(2, 30)
    hand = np.vstack([traj.hand, traj.hand[-1] + np.random.default_rng(0).normal(0, 0.01, (20, 3))])
    hand[30:, 2] = traj.hand[-1, 2]
    long = ReachTrajectory(t=np.arange(len(hand)) / RATE, hand=hand, target=2, layout="handover")
    pred = MedirlPredictor(**{**SMALL, "retracking": False})
    pred.restore(fitted.get_state(), fitted.fitted_layout)
    pred.reset(LAYOUT)
    lls = []
    for fr in frames_of(long):
        pred.update(fr)
        lls.append(pred.log_likelihood().copy())
    assert pred.arrived[2]
    settled = np.array(lls[32:])
    assert np.ptp(settled[:, 2]) == 0.0  # red frozen
    assert pred.log_likelihood()[2] > pred.log_likelihood()[[0, 1]].max()
    off = MedirlPredictor(**{**SMALL, "retracking": False, "stop_at_goal": False})
    off.restore(fitted.get_state(), fitted.fitted_layout)
    off.reset(LAYOUT)
    for fr in frames_of(long):
        off.update(fr)
    assert not off.arrived.any()


def test_a_bowl_the_hand_passes_over_loses_its_frozen_likelihood(
    fitted: MedirlPredictor,
) -> None:
    """A reach to the far green bowl through the near red bowl: red's goal cells absorb the path
    on the way, and once the hand has left them red is scored as a non-absorbing goal again
    (`goal_exit="rescore"`), so it ends below green; ``"keep"`` leaves red frozen at its entry
    value."""
    red, green = LAYOUT.targets[2], LAYOUT.targets[3]
    hand = np.vstack([min_jerk(LAYOUT.starts[0], red, 20), min_jerk(red, green, 20)[1:]])
    traj = ReachTrajectory(t=np.arange(len(hand)) / RATE, hand=hand, target=3, layout="handover")
    out = {}
    for mode in ("rescore", "keep"):
        pred = MedirlPredictor(**{**SMALL, "retracking": False, "goal_exit": mode})
        pred.restore(fitted.get_state(), fitted.fitted_layout)
        lls = []
        pred.reset(LAYOUT)
        for fr in frames_of(traj):
            pred.update(fr)
            lls.append(pred.log_likelihood().copy())
        assert pred.arrived[2] and pred.arrived[3]
        out[mode] = np.array(lls)
    inside = int(
        np.flatnonzero([fitted.fitted_state["goal"][2, fitted.grid.cell_of(p)] for p in hand])[0]
    )
    # identical while the path has not left red's goal cells
    np.testing.assert_array_equal(out["rescore"][: inside + 1], out["keep"][: inside + 1])
    assert out["keep"][-1, 2] == out["keep"][inside, 2]
    assert out["rescore"][-1, 2] < out["rescore"][-1, 3]
    assert out["rescore"][-1, 2] < out["keep"][-1, 2]
    with pytest.raises(ValueError, match="goal_exit"):
        MedirlPredictor(goal_exit="drop")


def test_extrapolation_weights_are_exact_on_lines() -> None:
    np.testing.assert_allclose(extrapolation_weights(2), [-1.0, 2.0], atol=1e-12)
    for w in (2, 3, 5, 8):
        wts = extrapolation_weights(w)
        t = np.arange(w) - (w - 1.0)
        np.testing.assert_allclose(wts @ (0.3 + 1.7 * t), 0.3 + 1.7, atol=1e-12)
        np.testing.assert_allclose(wts.sum(), 1.0, atol=1e-12)
    # noise gain of the one-step extrapolation: 5 with 2 points, 1.1 with 5
    assert abs(extrapolation_weights(2) @ extrapolation_weights(2) - 5.0) < 1e-12
    assert abs(extrapolation_weights(5) @ extrapolation_weights(5) - 1.1) < 1e-12
    with pytest.raises(ValueError, match="window"):
        extrapolation_weights(1)


def test_untrained_retracker_is_the_extrapolator_and_smooths_noise() -> None:
    """Zero decoder: the prediction is the line fitted to the last positions; on a noisy
    straight constant-speed path the 5-point base leaves less error than constant velocity."""
    torch.manual_seed(0)
    w = lstm_weights(build_lstm_net(hidden=4, layers=1, encoder=4))
    truth = np.column_stack([np.linspace(0.3, 0.9, 60), np.zeros(60), np.full(60, 0.75)])
    meas = truth + np.random.default_rng(1).normal(0, 0.01, truth.shape)
    err = {}
    for bw in (2, 5):
        out = Retracker(w, blend=0.5, spike_threshold_m=1.0, base_window=bw).run(meas)
        err[bw] = float(np.sqrt(np.mean((out[10:] - truth[10:]) ** 2)))
    assert err[5] < err[2]
    rt = Retracker(w, blend=1.0, spike_threshold_m=1.0, base_window=5)  # measurements kept
    for z in truth[:8]:
        rt.step(z)
    np.testing.assert_allclose(rt.pred_next, truth[8], atol=1e-9)  # exact on a line


def test_train_lstm_default_window_is_the_constant_velocity_base() -> None:
    paths = [straight_reach(k, 25).hand for k in range(4)]
    kw = {"hidden": 4, "layers": 1, "encoder": 4, "epochs": 2, "lr": 1e-2, "noise_m": 0.0}
    _, l2 = train_lstm(paths, seed=0, **kw)
    _, l2b = train_lstm(paths, seed=0, base_window=2, **kw)
    assert l2 == l2b
    _, l5 = train_lstm(paths, seed=0, base_window=5, **kw)
    assert l5 != l2
