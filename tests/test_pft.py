"""PFT: library statistics (Eq. 4), the online log posterior (Eq. 7) against a direct loop,
priors, starts, dropouts, bad input and checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
from _toy import toy_dataset

from baselines.base import Frame, frames_of, normalize_log
from baselines.dtw import align_to_reference
from baselines.features import fill_gaps
from baselines.pft import PFT
from human_models import ReachDataset, get_layout


@pytest.fixture(scope="module")
def data() -> tuple[ReachDataset, ReachDataset]:
    return toy_dataset("sort_bins", n_per_class=5, seed=3).split(
        "random", n_train_per_class=3, seed=0
    )


@pytest.fixture(scope="module")
def fitted(data) -> PFT:
    return PFT().fit(data[0])


def _run(p: PFT, traj, **kw):
    p.reset(get_layout(traj.layout), **kw)
    out = [p.update(f) for f in frames_of(traj)]
    return out


def test_library_shapes_and_eq4(fitted: PFT, data) -> None:
    lib = fitted.library
    c, ll, d = lib["mu"].shape
    assert c == 12 and d == 3 and lib["cov"].shape == (c, ll, d, d)
    assert np.all(lib["lengths"] > 0) and lib["lengths"].max() == ll
    # covariance positive definite everywhere it is used (ridge included)
    for k in range(c):
        n = lib["lengths"][k]
        assert np.all(np.linalg.eigvalsh(lib["cov"][k, :n]) >= 0.99e-4)


def test_single_demo_class_mean_is_that_demo() -> None:
    ds = toy_dataset("grid_2x2", n_per_class=2, seed=1)
    p = PFT(reg_covar=1e-3).fit(ds)
    lib = p.library
    tr = [t for t in ds if t.target == 0]
    origin = ds.layout.targets.mean(axis=0)
    # mean of the two demos aligned to the medoid (Eq. 4), covariance = sample cov + ridge
    feats = [t.hand - origin for t in tr]
    n0 = lib["lengths"][0]
    ref = feats[0] if len(feats[0]) == n0 else feats[1]
    aligned = np.stack([align_to_reference(f, ref)[0] for f in feats])
    assert np.allclose(lib["mu"][0, :n0], aligned.mean(axis=0))
    dev = aligned - aligned.mean(axis=0)
    cov = np.einsum("nli,nlj->lij", dev, dev) / 1 + 1e-3 * np.eye(3)
    assert np.allclose(lib["cov"][0, :n0], cov)


def test_log_posterior_matches_direct_eq7(fitted: PFT, data) -> None:
    """Vectorized update equals a per-class loop over Eq. 7 with an explicit DTW recursion."""
    traj = data[1][7]
    lib = fitted.library
    origin = data[0].layout.targets.mean(axis=0)
    _run(fitted, traj, start=traj.start)
    got = fitted.class_log_posterior()
    f = traj.hand - origin
    k = len(f)
    classes = range(traj.start * 4, traj.start * 4 + 4)
    for c in classes:
        n = lib["lengths"][c]
        mu, cov = lib["mu"][c, :n], lib["cov"][c, :n]
        inv = np.linalg.inv(cov)
        dlt = f[:, None, :] - mu[None]
        nll = 0.5 * np.einsum("tli,lij,tlj->tl", dlt, inv, dlt) + 0.5 * (
            3 * np.log(2 * np.pi) + np.linalg.slogdet(cov)[1]
        )
        d = np.full(n, np.inf)
        d[0] = nll[0, 0]
        for t in range(1, k):
            new = np.full(n, np.inf)
            for j in range(n):
                new[j] = nll[t, j] + min(d[j - s] for s in range(3) if j - s >= 0)
            d = new
        want = np.log(1 / 4) - d.min() / k  # uniform prior over the 4 classes of this start
        assert got[c] == pytest.approx(want, rel=1e-9, abs=1e-9)
    others = [c for c in range(12) if c not in classes]
    assert np.all(np.isneginf(got[others]))


def test_classifies_toy_reaches_and_start_restricts(fitted: PFT, data) -> None:
    correct = 0
    for traj in data[1]:
        correct += _run(fitted, traj, start=traj.start)[-1].top == traj.target
    assert correct / len(data[1]) > 0.9
    correct = sum(_run(fitted, t)[-1].top == t.target for t in data[1])  # start unknown
    assert correct / len(data[1]) > 0.8


def test_prior_shifts_belief_and_first_belief_is_prior(fitted: PFT, data) -> None:
    traj = data[1][0]
    prior = np.array([0.7, 0.1, 0.1, 0.1])
    fitted.reset(data[0].layout, start=traj.start, prior=prior)
    b0 = fitted.update(frames_of(traj)[0])
    # the first frame is near the common start: the prior dominates
    assert b0.top == 0
    lp = fitted.class_log_posterior()
    fitted.reset(data[0].layout, start=traj.start)
    fitted.update(frames_of(traj)[0])
    lu = fitted.class_log_posterior()
    ok = np.isfinite(lp)
    # Eq. 5: the log prior is additive
    diff = lp[ok] - lu[ok]
    assert np.allclose(diff, np.log(prior / 0.25)[np.arange(12)[ok] % 4])


def test_nan_frames_are_skipped_without_corrupting_alignment(fitted: PFT, data) -> None:
    traj = data[1][3]
    frames = frames_of(traj)
    clean = _run(fitted, traj, start=traj.start)[-1].probs
    fitted.reset(data[0].layout, start=traj.start)
    last = None
    for i, f in enumerate(frames):
        b = fitted.update(f)
        if i % 3 == 1:
            nan = Frame(t=f.t, hand=np.full(3, np.nan))
            b2 = fitted.update(nan)
            assert np.array_equal(b2.probs, b.probs)
        last = b
    assert np.allclose(last.probs, clean)


def test_hand_start_and_arm_features(data) -> None:
    for feats in ("hand_start", "arm"):
        p = PFT(features=feats).fit(data[0])
        acc = np.mean([_run(p, t, start=t.start)[-1].top == t.target for t in data[1]])
        assert acc > 0.8, feats


def test_bad_input(data) -> None:
    with pytest.raises(ValueError, match="features"):
        PFT(features="elbow")
    with pytest.raises(ValueError, match="unknown option"):
        PFT(reg_cov=1.0)
    few = toy_dataset("sort_bins", n_per_class=1, seed=0)
    with pytest.raises(ValueError, match="per motion class"):
        PFT().fit(few)
    missing = toy_dataset("sort_bins", n_per_class=3, targets=[0, 1, 2])
    with pytest.raises(ValueError, match="small_classes"):
        PFT().fit(missing)
    p = PFT(small_classes="pool").fit(missing)
    p.reset(missing.layout, start=0)
    b = [p.update(f) for f in frames_of(missing[0])][-1]
    assert b.probs[3] == 0.0 and b.top == 0
    p1 = PFT(small_classes="pool").fit(toy_dataset("grid_2x2", n_per_class=1))
    assert np.all(p1.library["lengths"] > 0)
    with pytest.raises(ValueError, match="fitted on layout"):
        PFT().fit(data[0]).reset(get_layout("grid_2x2"))
    with pytest.raises(RuntimeError, match="fit"):
        PFT().reset(data[0].layout)
    with pytest.raises(ValueError, match="start"):
        PFT().fit(data[0]).reset(data[0].layout, start=5)


def test_checkpoint_round_trip(fitted: PFT, data, tmp_path) -> None:
    path = fitted.save(tmp_path / "pft.npz")
    q = PFT.load(path)
    traj = data[1][2]
    a = _run(fitted, traj, start=traj.start)
    b = _run(q, traj, start=traj.start)
    assert all(np.array_equal(x.probs, y.probs) for x, y in zip(a, b, strict=True))


def test_normalize_consistency(fitted: PFT, data) -> None:
    traj = data[1][5]
    b = _run(fitted, traj)[-1]
    lp = fitted.class_log_posterior()
    assert np.allclose(b.probs, normalize_log(lp).reshape(3, 4).sum(axis=0))


def test_fill_gaps_interpolates_holds_the_ends_and_refuses_too_few_frames() -> None:
    t = np.arange(8.0)
    x = np.column_stack([2.0 * t, -t])
    gappy = x.copy()
    gappy[[0, 3, 4, 7]] = np.nan
    out = fill_gaps(gappy)
    np.testing.assert_allclose(out[1:7], x[1:7])  # exact on a line
    np.testing.assert_array_equal(out[0], x[1])  # ends hold the nearest valid row
    np.testing.assert_array_equal(out[7], x[6])
    assert np.isnan(gappy[3]).all()  # the input is left as it was
    one = np.full((5, 2), np.nan)
    one[2] = [1.0, 2.0]
    np.testing.assert_array_equal(fill_gaps(one, min_valid=1), np.tile([1.0, 2.0], (5, 1)))
    with pytest.raises(ValueError, match=r"1 valid .* fewer than 2"):
        fill_gaps(one)
    with pytest.raises(ValueError, match="0 valid"):
        fill_gaps(np.full((3, 2), np.nan), min_valid=1)
