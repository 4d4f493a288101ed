"""FST-Trans and the forecast comparators: DCT, shared-Value attention, losses, training,
checkpoints, streaming, determinism (hand-made smooth joint trajectories; no synthesis needed)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.fft
import torch

from baselines.base import frames_of
from baselines.forecast_baselines import (
    HAND_JOINT,
    LtdGcnPredictor,
    ZeroVelocityPredictor,
    fde,
    fill_missing,
    intent_probs,
    motion_windows,
    mpjpe,
    mpjpe_per_frame,
    pad_history,
    sequence_motions,
    train_forecaster,
    zero_velocity,
)
from baselines.fst_trans import (
    FstTrans,
    FstTransPredictor,
    SharedValueAttention,
    dct_matrix,
    fst_loss,
    velocity_acceleration,
    velocity_acceleration_loss,
)
from human_models import N_JOINTS, ReachDataset, ReachTrajectory, get_layout

torch.set_num_threads(1)

LAYOUT = get_layout("assembly")


def sine_dataset(n_seq: int = 3, n_steps: int = 3, frames: int = 20, seed: int = 0):
    """Task sequences of smooth joint motion: each joint a sum of slow sinusoids around a
    standing pose, cut into reaches that share ``meta["sequence"]``; hand = hand_r."""
    rng = np.random.default_rng(seed)
    base = np.column_stack(
        [np.linspace(0.0, 0.4, N_JOINTS), np.linspace(-0.2, 0.2, N_JOINTS), np.full(N_JOINTS, 1.3)]
    )
    trajs = []
    for s in range(n_seq):
        t_all = np.arange(n_steps * frames) / 30.0
        amp = rng.uniform(0.02, 0.1, (N_JOINTS, 3))
        freq = rng.uniform(0.3, 0.8, (N_JOINTS, 3))
        phase = rng.uniform(0, 2 * np.pi, (N_JOINTS, 3))
        joints = base + amp * np.sin(2 * np.pi * freq * t_all[:, None, None] + phase)
        for k in range(n_steps):
            sl = slice(k * frames, (k + 1) * frames)
            j = joints[sl]
            trajs.append(
                ReachTrajectory(
                    t=t_all[sl] - t_all[sl][0],
                    hand=j[:, HAND_JOINT["right"]],
                    joints=j,
                    target=int(rng.integers(LAYOUT.n_targets)),
                    subject=f"s{s % 2}",
                    layout=LAYOUT.name,
                    meta={"sequence": s, "step": k, "rate_hz": 30.0},
                )
            )
    return ReachDataset(trajs, LAYOUT)


@pytest.fixture(scope="module")
def data() -> ReachDataset:
    return sine_dataset()


# -- DCT -------------------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [1, 7, 55, 125])
def test_dct_matrix_is_scipy_orthonormal_dct(n: int) -> None:
    d = dct_matrix(n)
    x = np.random.default_rng(n).normal(size=(n, 4))
    np.testing.assert_allclose(d @ x, scipy.fft.dct(x, type=2, norm="ortho", axis=0), atol=1e-12)
    np.testing.assert_allclose(d.T @ d, np.eye(n), atol=1e-12)


def test_truncated_dct_reconstructs_smooth_padded_motion() -> None:
    t = np.arange(55) / 30.0
    x = 0.3 * np.sin(2 * np.pi * 0.5 * t) + 0.1 * np.cos(2 * np.pi * 0.9 * t) + 0.05 * t**2
    dl = dct_matrix(55)[:20]  # L = 20 (FST-Trans Sec. 4.3)
    e = dl.T @ (dl @ x) - x
    err = np.abs(e).max()
    # a 0.6 m-range signal within 1 cm everywhere and 3 mm RMS (the even extension of the
    # DCT-II leaves a slope kink at the ends, so coefficients decay only as 1/k²)
    assert err < 0.01 and np.sqrt(np.mean(e**2)) < 3e-3
    # the padded sequence has a kink at frame H; it is still reconstructed within 1 cm
    xp = pad_history(x[:25, None], 30)[:, 0]
    assert xp.shape == (55,) and np.all(xp[25:] == x[24])
    assert np.abs(dl.T @ (dl @ xp) - xp).max() < 0.01
    # dropping coefficients is lossy: L = 3 misses the detail
    d3 = dct_matrix(55)[:3]
    assert np.abs(d3.T @ (d3 @ x) - x).max() > 5 * err


# -- attention -------------------------------------------------------------------------------------
def _reference_attention(att: SharedValueAttention, h: np.ndarray) -> np.ndarray:
    """Eqs. 6–8, 12–14 with explicit loops (independent of the einsum implementation)."""
    L, J, d = h.shape
    P = att.n_heads
    dh = d // P

    def w(lin: torch.nn.Linear) -> np.ndarray:
        return lin.weight.detach().numpy().astype(np.float64).T  # x @ W

    qs, ks, qt, kt, v = (h @ w(m) for m in (att.q_s, att.k_s, att.q_t, att.k_t, att.v))

    def sm(a: np.ndarray) -> np.ndarray:
        e = np.exp(a - a.max(axis=-1, keepdims=True))
        return e / e.sum(axis=-1, keepdims=True)

    out = np.zeros_like(h)
    for p in range(P):
        c = slice(p * dh, (p + 1) * dh)
        u = np.zeros((L, J, dh))
        for t in range(L):  # spatial: per coefficient, J × J
            a_s = qs[t, :, c] @ ks[t, :, c].T / np.sqrt(d)
            u[t] = sm(a_s) @ v[t, :, c]
        for j in range(J):  # temporal: per joint, L × L
            a_t = qt[:, j, c] @ kt[:, j, c].T / np.sqrt(d)
            out[:, j, c] = sm(a_t) @ u[:, j]
    return out


def test_attention_matches_loop_reference() -> None:
    torch.manual_seed(0)
    att = SharedValueAttention(d_model=8, n_heads=2, dropout=0.0).eval()
    h = np.random.default_rng(1).normal(size=(5, N_JOINTS, 8))
    got = att(torch.as_tensor(h[None], dtype=torch.float32))[0].detach().numpy()
    np.testing.assert_allclose(got, _reference_attention(att, h), atol=1e-5)


def test_spatial_and_temporal_attention_share_one_value_tensor() -> None:
    net = FstTrans(n_frames=13, n_coeffs=6, d_model=8, n_layers=2, n_heads=2, d_ff=16)
    for blk in net.blocks:
        att = blk.attn
        names = {n for n, _ in att.named_parameters()}
        assert names == {"q_s.weight", "k_s.weight", "q_t.weight", "k_t.weight", "v.weight"}
        # 7 weight matrices per block, as the paper counts: Q_S, K_S, Q_T, K_T, V, W_1, W_2
        mats = [p for n, p in blk.named_parameters() if p.ndim == 2]
        assert len(mats) == 7
        # both paths run through V: zero V and the whole attention output vanishes
        h = torch.randn(2, 6, N_JOINTS, 8)
        assert att(h).abs().max() > 0
        with torch.no_grad():
            saved = att.v.weight.clone()
            att.v.weight.zero_()
            assert torch.count_nonzero(att.eval()(h)) == 0
            att.v.weight.copy_(saved)


# -- losses ----------------------------------------------------------------------------------------
def test_velocity_acceleration_known_answer() -> None:
    # a point moving at 1 cm/frame, then 2 cm/frame: v = 0.01 then 0.02, a = 0 except at the switch
    steps = np.array([0.0, 0.01, 0.02, 0.03, 0.05, 0.07, 0.09])
    x = torch.zeros(1, len(steps), 1, 3, dtype=torch.float64)
    x[0, :, 0, 0] = torch.as_tensor(steps)
    c = velocity_acceleration(x)[0, :, 0].numpy()
    np.testing.assert_allclose(c[:, 0], [0.01, 0.01, 0.02, 0.02, 0.02], atol=1e-12)
    np.testing.assert_allclose(c[:, 1], [0.0, 0.0, 0.01, 0.0, 0.0], atol=1e-12)


def test_velocity_acceleration_loss_zero_iff_dynamics_match() -> None:
    g = torch.Generator().manual_seed(0)
    truth = torch.cumsum(torch.randn(4, 20, N_JOINTS, 3, generator=g) * 0.01, dim=1)
    assert float(velocity_acceleration_loss(truth, truth)) == pytest.approx(0.0, abs=1e-9)
    noisy = truth + 0.005 * torch.randn(truth.shape, generator=g)
    assert float(velocity_acceleration_loss(noisy, truth)) > 1e-3
    # a rigid shift keeps every speed: the va term is blind to it, the reconstruction is not
    shifted = truth + 0.1
    assert float(velocity_acceleration_loss(shifted, truth)) == pytest.approx(0.0, abs=1e-9)
    assert float(fst_loss(shifted, truth, 0.1)) == pytest.approx(0.1 * np.sqrt(3), rel=1e-5)
    assert float(fst_loss(noisy, truth, 0.1)) > float(fst_loss(noisy, truth, 0.0))


# -- metrics ---------------------------------------------------------------------------------------
def test_mpjpe_and_fde_known_answers() -> None:
    truth = np.zeros((2, 10, N_JOINTS, 3))
    pred = truth.copy()
    pred[..., 0] = (np.arange(10) * 0.01)[None, :, None]  # error grows 1 cm per frame
    np.testing.assert_allclose(mpjpe_per_frame(pred, truth), np.arange(10) * 0.01)
    assert mpjpe(pred, truth) == pytest.approx(0.045)
    assert fde(pred, truth) == pytest.approx(0.09)
    with pytest.raises(ValueError):
        mpjpe(pred[:, :5], truth)


# -- data ------------------------------------------------------------------------------------------
def test_sequence_motions_follow_steps_and_windows_are_body_centred(data: ReachDataset) -> None:
    shuffled = data.subset(np.random.default_rng(0).permutation(len(data)))
    a, b = sequence_motions(data), sequence_motions(shuffled)
    assert len(a) == 3 and all(len(m) == 60 for m in a)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    w = motion_windows(a, history=5, horizon=8, stride=4)
    assert w.shape == (3 * ((60 - 13) // 4 + 1), 13, N_JOINTS, 3)
    np.testing.assert_allclose(w[:, 4, 0], 0.0, atol=1e-15)  # neck of frame H-1 at the origin
    bad = ReachDataset([data[0].replace(joints=None)], LAYOUT)
    with pytest.raises(ValueError, match="joints"):
        sequence_motions(bad)
    with pytest.raises(ValueError, match="joints"):
        FstTransPredictor.from_preset("tiny").fit(bad)


def test_fill_missing_repeats_previous_values() -> None:
    x = np.arange(12.0).reshape(4, 1, 3)
    x[1] = np.nan
    x[0, 0, 2] = np.nan
    y = fill_missing(x)
    # frame 1 repeats frame 0; the leading NaN takes the first valid value (frame 2's 8.0)
    np.testing.assert_array_equal(y[1], [[0.0, 1.0, 8.0]])
    np.testing.assert_array_equal(y[0], [[0.0, 1.0, 8.0]])
    np.testing.assert_array_equal(y[2:], x[2:])


# -- training --------------------------------------------------------------------------------------
def test_loss_falls_over_a_few_steps(data: ReachDataset) -> None:
    w = motion_windows(sequence_motions(data), 5, 8, 1)
    with torch.random.fork_rng():
        torch.manual_seed(0)
        net = FstTrans(
            13, 6, d_model=16, n_layers=2, n_heads=2, d_ff=32, dropout=0.0, input_residual=False
        )
        losses = train_forecaster(
            net,
            w,
            history=5,
            epochs=50,
            batch_size=32,
            lr=3e-3,
            lr_gamma=1.0,
            lr_decay_every=1,
            seed=0,
            loss_fn=fst_loss,
            progress=False,
            max_steps=40,
        )
    assert len(losses) == 40
    assert np.mean(losses[-5:]) < 0.5 * np.mean(losses[:3])


def test_determinism_for_a_seed(data: ReachDataset) -> None:
    cfg = FstTransPredictor.preset("tiny")
    a = FstTransPredictor(**cfg).fit(data).get_state()["weights"]
    b = FstTransPredictor(**cfg).fit(data).get_state()["weights"]
    c = FstTransPredictor(**{**cfg, "seed": 1}).fit(data).get_state()["weights"]
    assert all(np.array_equal(a[k], b[k]) for k in a)
    assert not all(np.array_equal(a[k], c[k]) for k in a)
    # training leaves the global torch RNG alone
    torch.manual_seed(5)
    r0 = torch.rand(3)
    torch.manual_seed(5)
    FstTransPredictor(**cfg).fit(data)
    assert torch.equal(torch.rand(3), r0)


# -- streaming, checkpoints ------------------------------------------------------------------------
@pytest.mark.parametrize("cls", [FstTransPredictor, LtdGcnPredictor, ZeroVelocityPredictor])
def test_save_load_gives_identical_beliefs(cls, data: ReachDataset, tmp_path) -> None:
    pred = cls.from_preset("tiny").fit(data)
    path = pred.save(tmp_path / "ckpt")
    loaded = cls.load(path)
    frames = [f for tr in data[:2] for f in frames_of(tr)]
    for p in (pred, loaded):
        p.reset(LAYOUT)
    for f in frames:
        b1, b2 = pred.update(f), loaded.update(f)
        b1.validate(LAYOUT.n_targets)
        assert b1.forecast.shape == (pred.config.horizon, N_JOINTS, 3)
        np.testing.assert_array_equal(b1.probs, b2.probs)
        np.testing.assert_array_equal(b1.forecast, b2.forecast)


def test_streaming_pads_history_and_repeats_nan_frames(data: ReachDataset) -> None:
    pred = FstTransPredictor.from_preset("tiny").fit(data)
    H = pred.config.history
    frames = frames_of(data[0])
    pred.reset(LAYOUT)
    b0 = pred.update(frames[0])
    np.testing.assert_allclose(b0.forecast, pred.forecast(np.repeat(frames[0].joints[None], H, 0)))
    b1 = pred.update(frames[1])
    expect = pred.forecast(np.stack([frames[0].joints, frames[1].joints]))
    np.testing.assert_allclose(b1.forecast, expect)
    # a frame with NaN joints repeats the previous frame
    nan_frame = type(frames[2])(
        t=frames[2].t, hand=frames[2].hand, joints=np.full((N_JOINTS, 3), np.nan)
    )
    b2 = pred.update(nan_frame)
    hist = np.stack([frames[0].joints, frames[1].joints, frames[1].joints])
    np.testing.assert_allclose(b2.forecast, pred.forecast(hist))
    assert np.all(np.isfinite(b2.probs))
    with pytest.raises(ValueError, match="joints"):
        pred.update(type(frames[0])(t=0.0, hand=frames[0].hand))


def test_forecast_every_reuses_the_last_forecast(data: ReachDataset) -> None:
    cfg = {**FstTransPredictor.preset("tiny"), "forecast_every": 3}
    pred = FstTransPredictor(**cfg).fit(data)
    pred.reset(LAYOUT)
    fc = [pred.update(f).forecast for f in frames_of(data[0])[:6]]
    assert np.array_equal(fc[0], fc[1]) and np.array_equal(fc[1], fc[2])
    assert not np.array_equal(fc[2], fc[3])


def test_zero_velocity_holds_the_last_pose(data: ReachDataset) -> None:
    hist = data[0].joints[:7]
    out = zero_velocity(hist, 9)
    assert out.shape == (9, N_JOINTS, 3)
    assert np.all(out == hist[-1])
    pred = ZeroVelocityPredictor(history=5, horizon=9).fit(data)
    np.testing.assert_allclose(pred.forecast(hist), out, atol=1e-12)
    # its belief: the target nearest to the current hand
    pred.reset(LAYOUT)
    j = np.array(data[0].joints[0])
    j[HAND_JOINT["right"]] = LAYOUT.targets[3] + [0.01, 0.0, 0.0]
    b = pred.update(type(frames_of(data[0])[0])(t=0.0, hand=j[10], joints=j))
    assert b.top == 3


def test_intent_probs_end_and_closest() -> None:
    targets = LAYOUT.targets
    path = np.linspace(targets[2], targets[4], 20)  # passes target 2, ends at target 4
    assert intent_probs(path, targets, 0.05, "end").argmax() == 4
    p_closest = intent_probs(path, targets, 0.05, "closest")
    assert p_closest[2] == pytest.approx(p_closest[4], rel=1e-6)
    prior = np.full(len(targets), 1e-3)
    prior[2] = 1.0
    assert intent_probs(path, targets, 0.05, "closest", prior / prior.sum()).argmax() == 2
    with pytest.raises(ValueError, match="intent"):
        FstTransPredictor(intent="nearest")


def test_config_validation_names_the_option() -> None:
    with pytest.raises(ValueError, match="n_heads"):
        FstTransPredictor(d_model=10, n_heads=4)
    with pytest.raises(ValueError, match="allowed"):
        FstTransPredictor(hidden_dim=3)
    # Paper Table 2: 1.852 M parameters. With d = 256, N = 4, L = 20 our network has exactly that
    # many when the FFN width equals d (7 d² per block: Q_S, K_S, Q_T, K_T, V, W_1, W_2), which
    # also checks there is no extra output projection; the text's width 1024 gives 3.43 M.
    paper = FstTransPredictor.from_preset("paper", d_ff=256)
    n_params = sum(p.numel() for p in paper.net.parameters())
    assert abs(n_params / 1e6 - 1.852) < 0.001
