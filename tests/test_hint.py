"""Tests of HINT (`baselines.hint`): Eq. 1 against numpy, positive definite precisions, training,
streaming = batch, checkpoints, dropouts, determinism and input validation.

Data: hand-made straight minimum-jerk reaches (no synthesis module needed), tiny networks.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from baselines.base import Frame, Predictor, frames_of
from baselines.hint import (
    HintConfig,
    HintNet,
    HintPredictor,
    precision_average,
    precision_average_step,
    precision_from_outputs,
)
from baselines.io import CheckpointError, load_predictor, read_header
from baselines.registry import make
from human_models import ReachDataset, ReachTrajectory, get_layout

torch.set_num_threads(1)

LAYOUT = get_layout("grid_2x2")


def min_jerk_reach(p0: np.ndarray, p1: np.ndarray, n: int, target: int) -> ReachTrajectory:
    """A straight minimum-jerk reach from p0 to p1 in n frames at 30 Hz."""
    s = np.linspace(0.0, 1.0, n)
    shape = 10 * s**3 - 15 * s**4 + 6 * s**5
    hand = p0 + shape[:, None] * (p1 - p0)
    return ReachTrajectory(
        t=np.arange(n) / 30.0, hand=hand, target=target, start=0, layout=LAYOUT.name
    )


def make_dataset(n_per_target: int = 4, seed: int = 0) -> ReachDataset:
    rng = np.random.default_rng(seed)
    trajs = []
    for k in range(LAYOUT.n_targets):
        for _ in range(n_per_target):
            p0 = LAYOUT.starts[0] + rng.normal(0.0, 0.03, 3)
            p1 = LAYOUT.targets[k] + rng.normal(0.0, 0.01, 3)
            trajs.append(min_jerk_reach(p0, p1, int(rng.integers(12, 20)), k))
    return ReachDataset(trajs, LAYOUT)


def tiny(**kw: object) -> HintPredictor:
    return HintPredictor.from_preset("tiny", **kw)


@pytest.fixture(scope="module")
def data() -> ReachDataset:
    return make_dataset()


@pytest.fixture(scope="module")
def fitted(data: ReachDataset) -> HintPredictor:
    return tiny(epochs=5).fit(data)


def stream(pred: HintPredictor, traj: ReachTrajectory) -> list:
    pred.reset(LAYOUT)
    return [pred.update(f) for f in frames_of(traj)]


def random_spd(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    a = rng.normal(size=(*shape, 2, 2))
    return a @ np.swapaxes(a, -1, -2) + 0.1 * np.eye(2)


# -- Eq. 1 ------------------------------------------------------------------------------------


def test_precision_average_matches_numpy_eq1() -> None:
    rng = np.random.default_rng(1)
    b, t, gamma = 3, 7, 0.7
    p_new = rng.normal(size=(b, t, 2))
    lam_new = random_spd(rng, (b, t))
    p, lam = precision_average(torch.from_numpy(p_new), torch.from_numpy(lam_new), gamma)
    # independent: Σ⁻¹ = Σ_new⁻¹ + γ Σ_old⁻¹, p = inv(Σ⁻¹) (Σ_new⁻¹ p_new + γ Σ_old⁻¹ p_old)
    for i in range(b):
        p_old, lam_old = np.zeros(2), np.zeros((2, 2))
        for j in range(t):
            lam_ref = lam_new[i, j] + gamma * lam_old
            p_ref = np.linalg.inv(lam_ref) @ (lam_new[i, j] @ p_new[i, j] + gamma * lam_old @ p_old)
            np.testing.assert_allclose(p[i, j].numpy(), p_ref, rtol=1e-10, atol=1e-12)
            np.testing.assert_allclose(lam[i, j].numpy(), lam_ref, rtol=1e-12)
            p_old, lam_old = p_ref, lam_ref
    # the first output is the network's own estimate
    np.testing.assert_allclose(p[:, 0].numpy(), p_new[:, 0], atol=1e-12)


def test_precision_average_known_answers() -> None:
    rng = np.random.default_rng(2)
    p_new = torch.from_numpy(rng.normal(size=(2, 5, 2)))
    lam = torch.from_numpy(np.broadcast_to(random_spd(rng, ()), (2, 5, 2, 2)).copy())
    # γ = 1 and equal precisions: the running mean; the precision adds up
    p, lam_avg = precision_average(p_new, lam, 1.0)
    running = torch.cumsum(p_new, 1) / torch.arange(1, 6, dtype=torch.float64)[None, :, None]
    np.testing.assert_allclose(p.numpy(), running.numpy(), atol=1e-12)
    np.testing.assert_allclose(lam_avg[:, -1].numpy(), 5 * lam[:, 0].numpy(), rtol=1e-12)
    # a new estimate with a huge precision dominates the old one
    big = 1e9 * torch.eye(2, dtype=torch.float64).expand(2, 2, 2)
    q, _ = precision_average_step(p[:, -1], lam_avg[:, -1], p_new[:, 0], big, 0.9)
    np.testing.assert_allclose(q.numpy(), p_new[:, 0].numpy(), atol=1e-7)


# -- positive definite precision --------------------------------------------------------------


def test_precision_from_outputs_is_positive_definite_for_any_output() -> None:
    rng = np.random.default_rng(3)
    m = torch.from_numpy(rng.normal(0.0, 20.0, size=(2000, 4)))
    m[:10] = torch.tensor([-50.0, 50.0, 50.0, -50.0], dtype=torch.float64)  # extreme outputs
    lam = precision_from_outputs(m, 1e-3).numpy()
    np.testing.assert_array_equal(lam, np.swapaxes(lam, -1, -2))
    assert np.all(np.linalg.eigvalsh(lam) > 0)
    # the 4 outputs: diagonal factor via softplus, off-diagonal the mean of m1 and m2
    one = precision_from_outputs(torch.tensor([[0.3, 0.2, 0.6, -0.1]], dtype=torch.float64), 0.0)
    l00, l10, l11 = np.log1p(np.exp(0.3)), 0.4, np.log1p(np.exp(-0.1))
    ref = np.array([[l00**2, l00 * l10], [l00 * l10, l10**2 + l11**2]])
    np.testing.assert_allclose(one[0].numpy(), ref, rtol=1e-12)


def test_network_and_belief_precisions_positive_definite(fitted: HintPredictor) -> None:
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(0)
        net = HintNet(HintConfig(**HintPredictor.preset("tiny")))
        x = 10.0 * torch.randn(4, 30, 3)
    with torch.no_grad():
        p_new, lam_new, _ = net(x)
        _, lam = precision_average(p_new, lam_new, 0.9)
    assert np.all(np.linalg.eigvalsh(lam_new.double().numpy()) > 0)
    assert np.all(np.linalg.eigvalsh(lam.double().numpy()) > 0)
    traj = make_dataset(1, seed=9)[0]
    for b in stream(fitted, traj):
        assert b.precision.shape == (2, 2)
        np.testing.assert_array_equal(b.precision, b.precision.T)
        assert np.all(np.linalg.eigvalsh(b.precision) > 0)


def test_hand_residual_adds_the_hand_to_the_position_output() -> None:
    """With the position layer zeroed, p_new is the hand's normalized (x, y) with the skip
    connection (default) and 0 without it (the paper's Fig. 2 output)."""
    x = torch.randn(2, 7, 3)
    for residual in (True, False):
        net = HintNet(HintConfig(**{**HintPredictor.preset("tiny"), "hand_residual": residual}))
        with torch.no_grad():
            net.position.weight.zero_()
            net.position.bias.zero_()
            p_new, _, _ = net(x)
        expected = x[..., :2] if residual else torch.zeros(2, 7, 2)
        torch.testing.assert_close(p_new, expected, rtol=0.0, atol=0.0)
    assert HintConfig().hand_residual


# -- training ---------------------------------------------------------------------------------


def test_loss_falls(data: ReachDataset) -> None:
    pred = tiny(epochs=20, lr=1e-2, batch_size=4).fit(data)
    h = pred.loss_history
    assert len(h) == 20 and all(np.isfinite(h))
    # 1.0 ≈ always predicting the targets' centroid; learning the reach direction goes well below
    assert h[-1] < 0.7 * h[0], h


def test_fit_is_deterministic_for_a_seed(data: ReachDataset) -> None:
    a, b = tiny(epochs=2, seed=4).fit(data), tiny(epochs=2, seed=4).fit(data)
    c = tiny(epochs=2, seed=5).fit(data)
    wa, wb, wc = (p.get_state()["weights"] for p in (a, b, c))
    assert all(np.array_equal(wa[k], wb[k]) for k in wa)
    assert a.loss_history == b.loss_history
    assert not all(np.array_equal(wa[k], wc[k]) for k in wa)


# -- streaming --------------------------------------------------------------------------------


def test_streaming_equals_batch(fitted: HintPredictor) -> None:
    traj = make_dataset(1, seed=7)[2]
    hand = traj.hand.copy()
    hand[4] = np.nan  # one dropout in the middle
    traj = traj.replace(hand=hand)
    beliefs = stream(fitted, traj)
    means, precs = fitted.predict_sequence(traj.hand)
    np.testing.assert_allclose(np.stack([b.mean for b in beliefs]), means, rtol=0, atol=1e-5)
    got = np.stack([b.precision for b in beliefs])
    np.testing.assert_allclose(got, precs, rtol=1e-5, atol=1e-5 * np.abs(precs).max())


def test_nan_frame_leaves_belief_unchanged(fitted: HintPredictor) -> None:
    frames = frames_of(make_dataset(1, seed=8)[1])
    fitted.reset(LAYOUT)
    before = [fitted.update(f) for f in frames[:5]][-1]
    after = fitted.update(Frame(t=frames[5].t, hand=np.full(3, np.nan)))
    assert after is before
    with_gap = fitted.update(frames[5])
    # skipping the NaN frame = never having seen it
    fitted.reset(LAYOUT)
    without = [fitted.update(f) for f in frames[:6]][-1]
    np.testing.assert_array_equal(with_gap.mean, without.mean)
    np.testing.assert_array_equal(with_gap.probs, without.probs)
    # a NaN first frame gives the uniform belief with no estimate
    fitted.reset(LAYOUT)
    first = fitted.update(Frame(t=0.0, hand=np.full(3, np.nan)))
    assert first.mean is None
    np.testing.assert_allclose(first.probs, np.full(LAYOUT.n_targets, 1 / LAYOUT.n_targets))


def test_probs_follow_the_classification_rule(fitted: HintPredictor) -> None:
    traj = make_dataset(1, seed=5)[3]
    xy = LAYOUT.targets[:, :2]
    for b in stream(fitted, traj):
        b.validate(LAYOUT.n_targets)
        assert b.top == fitted.nearest_target(b.mean)
        assert b.top == int(np.argmin(np.linalg.norm(xy - b.mean, axis=1)))
    maha = HintPredictor.from_preset("tiny", probs="mahalanobis")
    maha.restore(fitted.get_state(), fitted.fitted_layout)
    for b in stream(maha, traj):
        d = xy - b.mean
        assert b.top == int(np.argmin(np.einsum("ki,ij,kj->k", d, b.precision, d)))


# -- checkpoints ------------------------------------------------------------------------------


def test_save_load_gives_identical_beliefs(fitted: HintPredictor, tmp_path) -> None:
    path = fitted.save(tmp_path / "hint")
    loaded = Predictor.load(path)
    assert isinstance(loaded, HintPredictor) and loaded.config == fitted.config
    w0, w1 = fitted.get_state()["weights"], loaded.get_state()["weights"]
    assert all(np.array_equal(w0[k], w1[k]) for k in w0)
    traj = make_dataset(1, seed=6)[0]
    for a, b in zip(stream(fitted, traj), stream(loaded, traj), strict=True):
        np.testing.assert_array_equal(a.mean, b.mean)
        np.testing.assert_array_equal(a.precision, b.precision)
        np.testing.assert_array_equal(a.probs, b.probs)
    with pytest.raises(CheckpointError, match="layout"):
        load_predictor(path, layout=get_layout("sort_bins"))


def test_checkpoint_from_before_the_skip_connection_loads_without_it(
    data: ReachDataset, tmp_path
) -> None:
    """A checkpoint whose config has no ``hand_residual`` (written before the option existed)
    is rebuilt with the output it was trained with (`HintPredictor.legacy_defaults`), not with
    the new default, and streams the same beliefs."""
    old = tiny(epochs=2, hand_residual=False).fit(data)
    path = old.save(tmp_path / "old")
    header, arrays = read_header(path)
    del header["config"]["hand_residual"]
    blob = np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8)
    np.savez(path, __header__=blob, **arrays)
    loaded = load_predictor(path)
    assert loaded.config.hand_residual is False
    traj = make_dataset(1, seed=6)[0]
    for a, b in zip(stream(old, traj), stream(loaded, traj), strict=True):
        np.testing.assert_array_equal(a.mean, b.mean)


# -- validation -------------------------------------------------------------------------------


def test_bad_inputs_raise_clear_errors(fitted: HintPredictor) -> None:
    fitted.reset(LAYOUT)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        fitted.update(Frame(t=0.0, hand=np.zeros(2)))
    with pytest.raises(ValueError, match=r"\(T, 3\)"):
        fitted.predict_sequence(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="allowed"):
        make("hint", hidden=3)
    with pytest.raises(ValueError, match="isotropic"):
        HintPredictor(probs="euclid")
    with pytest.raises(ValueError, match="gamma"):
        HintPredictor(gamma=0.0)
    with pytest.raises(ValueError, match="encoder_sizes"):
        HintPredictor(encoder_sizes=128)
    with pytest.raises(RuntimeError, match="fit"):
        HintPredictor().reset(LAYOUT)
    with pytest.raises(RuntimeError, match="fit"):
        HintPredictor().predict_sequence(np.zeros((5, 3)))
    with pytest.raises(ValueError, match="layout"):
        fitted.reset(get_layout("sort_bins"))
