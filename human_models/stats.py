"""Bootstrap confidence intervals: the one implementation the leaderboard and RL share.

Percentile bootstrap of the mean, optionally hierarchical: resample the groups (seeds), then the
items within each drawn group, as rliable recommends for scores over runs.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

N_BOOT = 1000  # bootstrap replicates (the leaderboard's CIs)


@dataclass(frozen=True)
class MeanCI:
    """Mean of the finite values with a percentile-bootstrap interval
    (``dataclasses.asdict`` gives the record's ``{"mean", "lo", "hi", "n"}``).

    Attributes:
        mean: mean of the finite values (NaN when there are none).
        lo: lower end of the interval.
        hi: upper end.
        n: number of finite values.
    """

    mean: float
    lo: float
    hi: float
    n: int


def _members(values: ArrayLike, groups: ArrayLike | None) -> tuple[np.ndarray, list[np.ndarray]]:
    v = np.asarray(values, dtype=np.float64).ravel()
    g = np.zeros(v.size, dtype=np.int64) if groups is None else np.asarray(groups).ravel()
    if g.shape != v.shape:
        raise ValueError(f"groups has shape {g.shape}, values {v.shape}: give one group per value")
    ok = np.isfinite(v)
    v, g = v[ok], g[ok]
    return v, [v[g == u] for u in np.unique(g)]


def bootstrap_replicates(
    values: ArrayLike, groups: ArrayLike | None = None, *, n_boot: int = N_BOOT, seed: int = 0
) -> np.ndarray:
    """(n_boot,) bootstrap replicates of the mean of the finite `values`: draw the groups with
    replacement, then the items within each drawn group (one group when `groups` is None)."""
    _, members = _members(values, groups)
    out = np.full(n_boot, math.nan)
    if not members:
        return out
    rng = np.random.default_rng(seed)
    if len({m.size for m in members}) == 1:
        _equal_groups(np.stack(members), rng, out)
        return out
    for b in range(n_boot):
        pick = rng.integers(len(members), size=len(members))
        out[b] = np.concatenate(
            [members[i][rng.integers(members[i].size, size=members[i].size)] for i in pick]
        ).mean()
    return out


#: most items drawn at once by `_equal_groups` (bounds its memory: 8 bytes each)
_BLOCK_ITEMS = 1 << 20


def _equal_groups(table: np.ndarray, rng: np.random.Generator, out: np.ndarray) -> None:
    """`bootstrap_replicates` of a (groups, items) `table` into `out`, with the same draws in
    the same order as its loop: consecutive draws from one range are one call, and a draw from
    one value (a single group, or single items) takes nothing from `rng`; so one group's
    replicates are drawn in blocks, several groups' one replicate per call."""
    g, s = table.shape
    if g == 1:
        step = max(1, _BLOCK_ITEMS // s)
        for b0 in range(0, out.size, step):
            idx = rng.integers(s, size=(min(step, out.size - b0), s))
            out[b0 : b0 + idx.shape[0]] = table[0][idx].mean(axis=1)
        return
    for b in range(out.size):
        pick = rng.integers(g, size=(g,))  # the same draws as size=g, typed as an array
        out[b] = table[pick[:, None], rng.integers(s, size=(g, s))].mean()


def bootstrap_ci(
    values: ArrayLike,
    groups: ArrayLike | None = None,
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
    level: float = 0.95,
) -> MeanCI:
    """Mean and percentile-bootstrap interval at `level` of the finite `values` (replicates as
    `bootstrap_replicates`). No finite value gives NaNs; one gives (mean, mean)."""
    v, _ = _members(values, groups)
    if v.size == 0:
        return MeanCI(math.nan, math.nan, math.nan, 0)
    mean = float(v.mean())
    if v.size < 2:
        return MeanCI(mean, mean, mean, 1)
    stats = bootstrap_replicates(values, groups, n_boot=n_boot, seed=seed)
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(stats, [a, 1.0 - a])
    return MeanCI(mean, float(lo), float(hi), int(v.size))


def paired_bootstrap_ci(
    statistic: Callable[..., float],
    arrays: Sequence[ArrayLike],
    groups: ArrayLike | None = None,
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[float, float, float, np.ndarray]:
    """``statistic(*arrays)`` and its percentile-bootstrap interval at `level`, resampling the
    same items of every array together (paired): draw the groups with replacement, then the
    items within each drawn group. Returns (value, lo, hi, replicates)."""
    cols = [np.asarray(a, dtype=np.float64).ravel() for a in arrays]
    n = cols[0].size
    if any(c.size != n for c in cols):
        raise ValueError(f"paired arrays must have one length, got {[c.size for c in cols]}")
    g = np.zeros(n, dtype=np.int64) if groups is None else np.asarray(groups).ravel()
    if g.size != n:
        raise ValueError(f"groups has {g.size} values for {n} items: give one group per item")
    value = float(statistic(*cols))
    members = [np.flatnonzero(g == u) for u in np.unique(g)]
    reps = np.full(n_boot, math.nan)
    if n >= 2:
        rng = np.random.default_rng(seed)
        for b in range(n_boot):
            pick = rng.integers(len(members), size=len(members))
            idx = np.concatenate(
                [members[i][rng.integers(members[i].size, size=members[i].size)] for i in pick]
            )
            reps[b] = statistic(*(c[idx] for c in cols))
    ok = reps[np.isfinite(reps)]
    if ok.size == 0:
        return value, value, value, reps
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(ok, [a, 1.0 - a])
    return value, float(lo), float(hi), reps
