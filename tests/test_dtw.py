"""DTW against an independent implementation (dtaidistance) and the online form against the
open-end DTW recomputed from scratch on every prefix."""

from __future__ import annotations

import numpy as np
import pytest
from dtaidistance import dtw_ndim

from baselines.dtw import (
    OnlineDTW,
    align_to_reference,
    backtrack,
    dtw_accumulated,
    dtw_path,
    medoid_index,
    sqeuclidean_cost,
)


def open_end_accumulated(cost: np.ndarray, step: str, max_step: int = 2) -> np.ndarray:
    """The whole accumulated matrix (n, m) computed from scratch with plain loops, for the
    ``symmetric`` or ``asymmetric`` pattern (the reference for `OnlineDTW` and
    `dtw_accumulated`). Open-end DTW of the query prefix ``0..i`` is ``min_j D[i, j]``."""
    n, m = cost.shape
    d = np.full((n, m), np.inf)
    d[0, 0] = cost[0, 0]
    if step == "symmetric":
        for j in range(1, m):
            d[0, j] = d[0, j - 1] + cost[0, j]
    for i in range(1, n):
        for j in range(m):
            if step == "symmetric":
                best = d[i - 1, j]
                if j > 0:
                    best = min(best, d[i - 1, j - 1], d[i, j - 1])
            else:
                best = min(d[i - 1, j - s] for s in range(max_step + 1) if j - s >= 0)
            d[i, j] = cost[i, j] + best
    return d


@pytest.mark.parametrize("seed", range(6))
def test_full_dtw_matches_dtaidistance(seed: int) -> None:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(int(rng.integers(1, 40)), 3))
    y = rng.normal(size=(int(rng.integers(1, 40)), 3))
    # dtaidistance reports sqrt(sum of squared distances along the path)
    assert dtw_path(x, y)[0] == pytest.approx(dtw_ndim.distance(x, y) ** 2, rel=1e-10)


def test_path_cost_equals_distance_and_is_monotone() -> None:
    rng = np.random.default_rng(1)
    x, y = rng.normal(size=(17, 2)), rng.normal(size=(23, 2))
    d, path = dtw_path(x, y)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (16, 22)
    steps = np.diff(path, axis=0)
    assert np.all((steps >= 0) & (steps <= 1)) and np.all(steps.sum(axis=1) >= 1)
    c = sqeuclidean_cost(x, y)
    assert c[path[:, 0], path[:, 1]].sum() == pytest.approx(d)


def test_identical_series_have_zero_distance_and_diagonal_path() -> None:
    x = np.linspace(0, 1, 12)[:, None] * [1.0, 2.0]
    d, path = dtw_path(x, x)
    assert d == 0.0
    assert np.array_equal(path[:, 0], path[:, 1])


@pytest.mark.parametrize("seed", range(3))
@pytest.mark.parametrize("max_step", [1, 2, 3])
@pytest.mark.parametrize("flat", [False, True])
def test_online_equals_open_end_from_scratch_on_every_prefix(
    seed: int, max_step: int, flat: bool
) -> None:
    """Every prefix, every reference (one of a single step, one shorter than ``max_step``), the
    costs given padded (what lies past a reference's length ignored) or flat."""
    rng = np.random.default_rng(seed)
    lengths = np.array([9, 1, 25, 2, 14])
    q = rng.normal(size=(20, 2))
    refs = [rng.normal(size=(n, 2)) for n in lengths]
    online = OnlineDTW(lengths, max_step=max_step)
    pad = np.full((len(refs), lengths.max()), -123.0)  # garbage beyond a reference's length
    for i in range(len(q)):
        cost = pad.copy()
        for c, r in enumerate(refs):
            cost[c, : len(r)] = sqeuclidean_cost(q[i : i + 1], r)[0]
        if flat:
            cost = np.concatenate([row[:n] for row, n in zip(cost, lengths, strict=True)])
        got = online.step(cost)
        for c, r in enumerate(refs):
            acc = open_end_accumulated(sqeuclidean_cost(q[: i + 1], r), "asymmetric", max_step)
            want = acc[i].min()
            if np.isinf(want):
                assert np.isinf(got[c])
            else:
                assert got[c] == pytest.approx(want, rel=1e-9)


def test_asymmetric_cost_sums_one_term_per_query_frame() -> None:
    # constant cost 1 everywhere: every path over K frames costs exactly K
    online = OnlineDTW(np.array([5, 30]), max_step=2)
    for _ in range(1, 12):
        out = online.step(np.ones((2, 30)))
    assert np.allclose(out, 11.0)
    # a length-5 reference is never followed beyond its index 4
    assert online.column is not None and np.all(np.isinf(online.column[0, 5:]))


def test_batched_accumulated_matches_single() -> None:
    rng = np.random.default_rng(2)
    c = rng.uniform(size=(3, 8, 10))
    acc = dtw_accumulated(c)
    for b in range(3):
        assert np.allclose(acc[b], dtw_accumulated(c[b]))
        assert np.allclose(acc[b], open_end_accumulated(c[b], "symmetric"))


def test_medoid_and_alignment() -> None:
    base = np.sin(np.linspace(0, np.pi, 30))[:, None]
    series = [base, base[::2], np.sin(np.linspace(0, np.pi, 45))[:, None], base + 0.5]
    assert medoid_index(series) != 3  # the offset series is the outlier
    warped, phase = align_to_reference(series[1], base)
    assert warped.shape == base.shape
    assert np.all(np.diff(phase) >= 0) and phase[0] == 0.0 and phase[-1] > 0.95
    assert np.abs(warped - base).max() < 0.15


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="lengths"):
        OnlineDTW(np.array([0]))
    with pytest.raises(ValueError, match="max_step"):
        OnlineDTW(np.array([3]), max_step=0)
    with pytest.raises(ValueError, match="expected"):
        OnlineDTW(np.array([3, 2])).step(np.zeros(4))  # neither (2, 3) nor (5,)
    assert backtrack(np.zeros((1, 1))).tolist() == [[0, 0]]
