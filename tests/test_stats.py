"""The bootstrap's fast paths give the replicates of its defining loop, bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest

from human_models.stats import bootstrap_ci, bootstrap_replicates


def _loop(values: np.ndarray, groups: np.ndarray | None, n_boot: int, seed: int) -> np.ndarray:
    """The definition: draw the groups with replacement, then the items within each."""
    v = np.asarray(values, dtype=np.float64)
    g = np.zeros(v.size, dtype=np.int64) if groups is None else np.asarray(groups)
    ok = np.isfinite(v)
    members = [v[ok][g[ok] == u] for u in np.unique(g[ok])]
    out = np.full(n_boot, math.nan)
    if not members:
        return out
    rng = np.random.default_rng(seed)
    for b in range(n_boot):
        pick = rng.integers(len(members), size=len(members))
        out[b] = np.concatenate(
            [members[i][rng.integers(members[i].size, size=members[i].size)] for i in pick]
        ).mean()
    return out


@pytest.mark.parametrize(
    "sizes",
    [[1], [2], [37], [500], [3, 3, 3], [1, 1], [40, 40], [5, 9], [1, 20, 3], [200] * 5],
)
def test_replicates_equal_the_defining_loop(sizes: list[int]) -> None:
    rng = np.random.default_rng(sum(sizes))
    values = rng.normal(3.0, 10.0, size=sum(sizes)) * rng.uniform(0.1, 1e3)
    groups = np.repeat(np.arange(len(sizes)) * 7, sizes)
    values[rng.random(values.size) < 0.05] = np.nan  # NaN items are dropped first
    for seed in (0, 11):
        got = bootstrap_replicates(values, groups, n_boot=300, seed=seed)
        np.testing.assert_array_equal(got, _loop(values, groups, 300, seed))
    if len(sizes) == 1:
        got = bootstrap_replicates(values, None, n_boot=300, seed=4)
        np.testing.assert_array_equal(got, _loop(values, None, 300, 4))


def test_blocks_do_not_change_the_draws(monkeypatch: pytest.MonkeyPatch) -> None:
    """One group drawn in blocks of a few replicates gives the one-block replicates."""
    import human_models.stats as stats

    values = np.random.default_rng(1).random(301)
    whole = bootstrap_replicates(values, n_boot=97, seed=2)
    monkeypatch.setattr(stats, "_BLOCK_ITEMS", 301 * 3)
    np.testing.assert_array_equal(bootstrap_replicates(values, n_boot=97, seed=2), whole)


def test_interval_of_nothing_and_of_one_value() -> None:
    assert math.isnan(bootstrap_ci([math.nan]).mean)
    one = bootstrap_ci([2.5])
    assert (one.mean, one.lo, one.hi, one.n) == (2.5, 2.5, 2.5, 1)
