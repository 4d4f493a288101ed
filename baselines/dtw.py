"""Dynamic time warping: full DTW (library building) and incremental open-end DTW (online).

PFT (Pérez-D'Arpino & Shah 2015, Sec. III–IV) aligns the training demonstrations with *full* DTW,
O(n·m), and the partial test reach to each library with *online* DTW, which in its incremental form
costs O(1) per new frame in the length of the observed prefix: only the newest column of the
accumulated-cost matrix is computed from the previous one. Here the column has one entry per
library step, and all motion classes are processed together in one flat array (the libraries'
steps one after the other), so one update is a few numpy operations whatever the number of
classes.

Step patterns (names as in Giorgino's dtw package):

- full DTW (`dtw_accumulated`) is ``symmetric``: steps (1, 0), (0, 1), (1, 1), every step adding
  the local cost of the cell it enters — equal to `dtaidistance`'s with squared local costs.
- online DTW (`OnlineDTW`) is ``asymmetric``: every query frame advances by exactly one and the
  library by 0, 1, …, `max_step` steps, so a path over K query frames sums exactly K local costs.
  PFT's Eq. 7 is a time average over the K observed frames of a log-likelihood evaluated at the
  library step matched to each frame; with this pattern the open-end DTW cost divided by K *is*
  that average (negative costs are no problem: all paths have K terms).

Index convention: the query (observed reach) is the first axis ``i``, the reference (library) the
second ``j``; ``D[i, j]`` is the cost of the best path from (0, 0) to (i, j).
"""

from __future__ import annotations

import numpy as np


def sqeuclidean_cost(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """(n, m) squared Euclidean distances between the rows of x (n, d) and y (m, d)."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if x.ndim == 1:
        x = x[:, None]
    if y.ndim == 1:
        y = y[:, None]
    diff = x[:, None, :] - y[None, :, :]
    return np.einsum("ijk,ijk->ij", diff, diff)


def _symmetric_row(prev: np.ndarray | None, c: np.ndarray) -> np.ndarray:
    """Next row of the symmetric recursion, vectorized along the last axis.

    ``D[j] = c[j] + min(prev[j], prev[j-1], D[j-1])`` is a min-plus scan; with prefix sums
    ``S[j] = c[0] + … + c[j]`` it is ``D[j] = S[j] + cummin_k≤j(a[k] - S[k])`` where
    ``a[k] = c[k] + min(prev[k], prev[k-1])``. Entries with +inf cost must only be trailing.
    """
    finite = np.isfinite(c)
    c0 = np.where(finite, c, 0.0)
    s = np.cumsum(c0, axis=-1)
    if prev is None:
        out = s
    else:
        best = prev.copy()
        np.minimum(best[..., 1:], prev[..., :-1], out=best[..., 1:])
        a = c0 + best
        out = s + np.minimum.accumulate(a - s, axis=-1)
    return np.where(finite, out, np.inf)


def dtw_accumulated(cost: np.ndarray) -> np.ndarray:
    """Accumulated cost matrix of full symmetric DTW for a local cost matrix.

    Args:
        cost: (..., n, m) local costs (leading axes are a batch); +inf marks padded cells, which
            must be trailing along the last axis.

    Returns:
        (..., n, m) array ``D``; the DTW distance of the full series is ``D[..., -1, -1]``.
    """
    cost = np.asarray(cost, dtype=np.float64)
    out = np.empty_like(cost)
    prev = None
    for i in range(cost.shape[-2]):
        prev = _symmetric_row(prev, cost[..., i, :])
        out[..., i, :] = prev
    return out


def dtw_path(x: np.ndarray, y: np.ndarray) -> tuple[float, np.ndarray]:
    """Full DTW distance and the optimal path.

    Returns:
        distance: the minimum over warping paths of the summed squared Euclidean distances
            (``dtaidistance.dtw.distance(x, y) ** 2``, which reports the square root).
        path: (P, 2) index pairs (i into x, j into y), from (0, 0) to (n-1, m-1).
    """
    d = dtw_accumulated(sqeuclidean_cost(x, y))
    return float(d[-1, -1]), backtrack(d)


def backtrack(d: np.ndarray) -> np.ndarray:
    """Optimal symmetric warping path (P, 2) through an accumulated cost matrix (n, m).

    Ties prefer the diagonal, then the query-only, then the reference-only step."""
    i, j = d.shape[0] - 1, d.shape[1] - 1
    path = [(i, j)]
    while i > 0 or j > 0:
        if i == 0:
            j -= 1
        elif j == 0:
            i -= 1
        else:
            k = int(np.argmin((d[i - 1, j - 1], d[i - 1, j], d[i, j - 1])))
            i, j = ((i - 1, j - 1), (i - 1, j), (i, j - 1))[k]
        path.append((i, j))
    return np.array(path[::-1], dtype=np.int64)


class OnlineDTW:
    """Incremental open-end DTW (asymmetric pattern) of one growing query against C references
    at once.

    The state is the newest column of the accumulated-cost matrix of every reference, kept flat:
    the references' steps one after the other, without padding (`column` shows it as a (C, L)
    array, +inf past each reference's length). `step` takes the local costs of the new query
    frame against every reference step and updates the column in O(total steps) numpy work,
    independent of how many frames came before.

    Args:
        lengths: (C,) number of steps of each reference.
        max_step: largest advance along a reference per query frame; a reference may then be
            followed up to `max_step` times faster than it was recorded.
    """

    def __init__(self, lengths: np.ndarray, max_step: int = 2) -> None:
        if int(max_step) < 1:
            raise ValueError(f"max_step must be >= 1, got {max_step}")
        lengths = np.asarray(lengths, dtype=np.int64)
        if lengths.ndim != 1 or lengths.size == 0 or np.any(lengths < 1):
            raise ValueError("lengths must be a non-empty 1-D array of positive step counts")
        self.lengths = lengths
        self.max_step = int(max_step)
        self.valid = np.arange(int(lengths.max()))[None, :] < lengths[:, None]
        #: (C,) where each reference's steps begin in the flat column; its total size
        self.offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]])
        self.size = int(lengths.sum())
        #: for j = 1 .. max_step - 1: the flat index of step j of every reference that has one
        self._heads = [self.offsets[lengths > j] + j for j in range(1, self.max_step)]
        self.reset()

    def reset(self) -> None:
        """Forget the query (start a new one)."""
        self._flat: np.ndarray | None = None
        self.n_steps = 0

    @property
    def column(self) -> np.ndarray | None:
        """(C, L) the newest column (+inf past each reference's length); None before a frame."""
        if self._flat is None:
            return None
        out = np.full(self.valid.shape, np.inf)
        out[self.valid] = self._flat
        return out

    def step(self, cost: np.ndarray) -> np.ndarray:
        """Add one query frame.

        Args:
            cost: local cost of the new frame against every step of every reference: (C, L)
                (entries past a reference's length are ignored) or flat (`size`,), the
                references' steps one after the other.

        Returns:
            (C,) open-end DTW cost of the query so far: the minimum over reference steps of the
            accumulated cost (+inf for a reference that cannot be reached).
        """
        cost = np.asarray(cost, dtype=np.float64)
        if cost.ndim == 2 and cost.shape == self.valid.shape:
            cost = cost[self.valid]  # row by row: the flat order
        elif cost.shape != (self.size,):
            raise ValueError(
                f"cost has shape {cost.shape}: expected {self.valid.shape} or ({self.size},)"
            )
        prev = self._flat
        if prev is None:
            new = np.full(self.size, np.inf)
            new[self.offsets] = cost[self.offsets]
        else:
            new = self._best_predecessors(prev)
            new += cost
        self._flat = new
        self.n_steps += 1
        return np.minimum.reduceat(new, self.offsets)

    def _best_predecessors(self, prev: np.ndarray) -> np.ndarray:
        """The smallest of steps j - max_step .. j of the previous (flat) column, at every j.

        The shifts run over the whole flat column; the first max_step steps of each reference,
        where a shift reached into the reference before, are redone."""
        new = np.empty_like(prev)
        np.minimum(prev[1:], prev[:-1], out=new[1:])
        for s in range(2, self.max_step + 1):
            np.minimum(new[s:], prev[:-s], out=new[s:])
        new[self.offsets] = prev[self.offsets]
        for idx in self._heads:  # steps 1 .. max_step - 1, in order
            new[idx] = np.minimum(prev[idx], new[idx - 1])
        return new


def medoid_index(series: list[np.ndarray]) -> int:
    """Index of the series with the smallest summed full DTW distance to the others."""
    n = len(series)
    if n <= 2:
        # any of one or two series is a medoid; prefer the longer (covers the whole motion)
        return int(np.argmax([len(s) for s in series]))
    pairs = [(a, b) for a in range(n) for b in range(a + 1, n)]
    na = max(len(s) for s in series)
    cost = np.zeros((len(pairs), na, na))
    for p, (a, b) in enumerate(pairs):
        c = sqeuclidean_cost(series[a], series[b])
        cost[p, : c.shape[0], : c.shape[1]] = c
        cost[p, :, c.shape[1] :] = np.inf  # padded columns trail; padded rows never read
    acc = dtw_accumulated(cost)
    dist = np.zeros((n, n))
    for p, (a, b) in enumerate(pairs):
        dist[a, b] = dist[b, a] = acc[p, len(series[a]) - 1, len(series[b]) - 1]
    return int(np.argmin(dist.sum(axis=1)))


def align_to_reference(series: np.ndarray, reference: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Warp `series` (T, d) onto the time axis of `reference` (L, d) with full DTW.

    Returns:
        warped: (L, d), at each reference step the mean of the series frames matched to it.
        phase_of_frame: (T,) for every series frame, the mean reference step matched to it,
            divided by L - 1 (the frame's phase in [0, 1]).
    """
    _, path = dtw_path(series, reference)
    ll, t = len(reference), len(series)
    d = series.shape[1]
    sums = np.zeros((ll, d))
    counts = np.zeros(ll)
    np.add.at(sums, path[:, 1], series[path[:, 0]])
    np.add.at(counts, path[:, 1], 1.0)
    warped = sums / counts[:, None]
    jsum = np.zeros(t)
    jcount = np.zeros(t)
    np.add.at(jsum, path[:, 0], path[:, 1].astype(np.float64))
    np.add.at(jcount, path[:, 0], 1.0)
    phase = jsum / jcount / max(ll - 1, 1)
    return warped, phase
