"""The grid MDP of MEDIRL (Mitra et al., Sec. III-A) and its soft Bellman machinery (Eqs. 6–8).

The (x, y) plane is cut into an ``n × n`` grid with five forward actions (`ACTIONS`); soft value
iteration gives ``V_G``, the soft policy ``π_G`` and, by policy propagation, the expected state
visitation frequencies the MEDIRL gradient needs. See `baselines.medirl` for the model.

The grid lies in the *grid frame*: the world (x, y) turned by a multiple of 90° so that its rows
run forward, away from the person (`FORWARD_AXES`, `to_grid_xy`; the world frame itself when the
person faces +x, as on every built-in layout).

Units: metres; cells are indices ``s = i · n + j``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from human_models import Layout

#: The five forward actions (Sec. III-A): name, row step (forward), column step (left).
ACTIONS: tuple[tuple[str, int, int], ...] = (
    ("up", 1, 0),
    ("left", 0, 1),
    ("right", 0, -1),
    ("up-left", 1, 1),
    ("up-right", 1, -1),
)

ForwardAxis = Literal["+x", "-x", "+y", "-y"]
#: World-to-grid matrices (rotations by multiples of 90°): the grid's rows run along the forward
#: axis, its columns along the axis to the person's left of it (+y when facing +x).
FORWARD_AXES: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "+x": ((1.0, 0.0), (0.0, 1.0)),
    "+y": ((0.0, 1.0), (-1.0, 0.0)),
    "-x": ((-1.0, 0.0), (0.0, -1.0)),
    "-y": ((0.0, -1.0), (1.0, 0.0)),
}


def layout_forward_axis(layout: Layout) -> ForwardAxis:
    """The world axis (±x, ±y) nearest the direction, in the (x, y) plane, from the person
    (the centroid of `layout`'s ``human_bases``) to the centroid of its targets: "forward", away
    from the person (+x on every built-in layout, where the person faces +x; any axis on a layout
    fitted to recorded data in its own frame)."""
    d = layout.targets[:, :2].mean(axis=0) - layout.human_bases[:, :2].mean(axis=0)
    if abs(float(d[0])) >= abs(float(d[1])):
        return "+x" if d[0] >= 0 else "-x"
    return "+y" if d[1] > 0 else "-y"


def axes_matrix(axis: str) -> np.ndarray:
    """(2, 2) world-to-grid matrix of forward axis `axis` (`FORWARD_AXES`)."""
    if axis not in FORWARD_AXES:
        raise ValueError(f"unknown forward axis {axis!r}; expected one of {tuple(FORWARD_AXES)}")
    return np.array(FORWARD_AXES[axis], dtype=np.float64)


def to_grid_xy(xy: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(..., 2) grid-frame (x, y) of world points (..., >=2), metres; the world's own (x, y)
    unchanged (the same floats) when `axes` is the identity."""
    xy = np.asarray(xy, dtype=np.float64)[..., :2]
    if np.array_equal(axes, np.eye(2)):
        return xy
    return xy @ np.asarray(axes).T


def to_world_xy(xy: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """(..., 2) world (x, y) of grid-frame points (..., 2): the inverse of `to_grid_xy`."""
    xy = np.asarray(xy, dtype=np.float64)
    if np.array_equal(axes, np.eye(2)):
        return xy
    return xy @ np.asarray(axes)


@dataclass(frozen=True)
class Grid:
    """An ``n × n`` grid over the rectangle `low_xy`–`high_xy` (metres, grid frame x, y).

    Cell ``s = i · n + j``: row ``i`` along x (forward), column ``j`` along y (left).
    """

    low_xy: tuple[float, float]
    high_xy: tuple[float, float]
    n: int

    def __post_init__(self) -> None:
        if self.n < 2:
            raise ValueError(f"grid size must be >= 2, got {self.n}")
        if not (self.high_xy[0] > self.low_xy[0] and self.high_xy[1] > self.low_xy[1]):
            raise ValueError(
                f"grid bounds must satisfy high > low, got {self.low_xy}, {self.high_xy}"
            )

    @property
    def n_states(self) -> int:
        return self.n * self.n

    @property
    def cell_m(self) -> np.ndarray:
        """(2,) cell size along x and y, metres."""
        return (np.asarray(self.high_xy) - np.asarray(self.low_xy)) / self.n

    def centers(self) -> np.ndarray:
        """(S, 2) cell centres, metres."""
        idx = (np.arange(self.n) + 0.5)[:, None] * self.cell_m[None, :] + np.asarray(self.low_xy)
        ii, jj = np.meshgrid(idx[:, 0], idx[:, 1], indexing="ij")
        return np.column_stack([ii.ravel(), jj.ravel()])

    def cell_of(self, xy: np.ndarray) -> int:
        """The cell holding point `xy` (2,), clamped to the grid."""
        ij = np.floor((np.asarray(xy[:2], dtype=np.float64) - self.low_xy) / self.cell_m)
        i = min(max(int(ij[0]), 0), self.n - 1)
        j = min(max(int(ij[1]), 0), self.n - 1)
        return i * self.n + j

    def contains(self, xy: np.ndarray) -> bool:
        """Whether point `xy` (2,) lies in the grid's rectangle."""
        x, y = float(xy[0]), float(xy[1])
        return bool(
            self.low_xy[0] <= x <= self.high_xy[0] and self.low_xy[1] <= y <= self.high_xy[1]
        )

    def cells_of(self, xy: np.ndarray) -> np.ndarray:
        """(T,) cells of points (T, 2), clamped."""
        ij = np.floor((np.asarray(xy, dtype=np.float64)[:, :2] - self.low_xy) / self.cell_m)
        ij = np.clip(ij, 0, self.n - 1).astype(np.int64)
        return ij[:, 0] * self.n + ij[:, 1]

    def successors(self) -> np.ndarray:
        """(S, A) next cell of each action, -1 where the action leaves the grid."""
        n = self.n
        out = np.full((n * n, len(ACTIONS)), -1, dtype=np.int64)
        for s in range(n * n):
            i, j = divmod(s, n)
            for a, (_, di, dj) in enumerate(ACTIONS):
                if 0 <= i + di < n and 0 <= j + dj < n:
                    out[s, a] = (i + di) * n + (j + dj)
        return out

    def line(self, s0: int, s1: int) -> list[int]:
        """Cells entered going straight from `s0` to `s1` (excluding `s0`, ending at `s1`):
        ``max(|Δi|, |Δj|)`` steps, each of at most one row and one column."""
        i0, j0 = divmod(int(s0), self.n)
        i1, j1 = divmod(int(s1), self.n)
        k = max(abs(i1 - i0), abs(j1 - j0))
        return [
            round(i0 + (i1 - i0) * t / k) * self.n + round(j0 + (j1 - j0) * t / k)
            for t in range(1, k + 1)
        ]

    def forward_cell(self, cell: int, prev: int | None) -> int:
        """`cell` with its row raised to `prev`'s row if it lies behind it (the MDP has forward
        actions only, so a step back along x, e.g. tracking jitter, is read as no progress)."""
        if prev is None:
            return int(cell)
        i, j = divmod(int(cell), self.n)
        return max(i, int(prev) // self.n) * self.n + j

    def path_cells(
        self, xy: np.ndarray, goal: np.ndarray | None = None, *, forward: bool = False
    ) -> np.ndarray:
        """The state sequence of a path (T, 2): cells with repeats dropped and jumps filled by
        `line`, cut after the first cell in `goal` (a (S,) bool mask) if given; with `forward`
        each cell goes through `forward_cell` first (row = running maximum)."""
        cells = self.cells_of(xy)
        if forward:
            cells = cells.copy()
            for t in range(1, len(cells)):
                cells[t] = self.forward_cell(int(cells[t]), int(cells[t - 1]))
        out = [int(cells[0])]
        for c in cells[1:]:
            if goal is not None and goal[out[-1]]:
                break
            if c != out[-1]:
                for m in self.line(out[-1], int(c)):
                    out.append(m)
                    if goal is not None and goal[m]:
                        break
        return np.asarray(out, dtype=np.int64)


def reach_grid(
    paths: list[np.ndarray],
    layout: Layout,
    n: int,
    margin_m: float,
    axes: np.ndarray | None = None,
) -> Grid:
    """The smallest square ``n × n`` grid (square cells, as the paper's 2 cm ones) centred on the
    box holding the 0.5–99.5 % percentiles of the points of `paths` (each (T, >=2), metres, in
    the grid frame) and the target discs, grown by `margin_m` on each side (points outside are
    clamped). `axes` is the world-to-grid matrix (`axes_matrix`; None = the world's x, y)."""
    pts = np.vstack([np.asarray(p, dtype=np.float64)[:, :2] for p in paths])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    tg = to_grid_xy(layout.targets, np.eye(2) if axes is None else axes)
    rad = np.asarray(layout.target_radius_m, dtype=np.float64)[:, None]
    # robust extent: tracker spikes that survive re-tracking must not stretch the grid
    plo, phi = np.percentile(pts, [0.5, 99.5], axis=0)
    lo = np.minimum(plo, (tg - rad).min(axis=0)) - margin_m
    hi = np.maximum(phi, (tg + rad).max(axis=0)) + margin_m
    centre, half = (lo + hi) / 2.0, float(np.max(hi - lo)) / 2.0
    return Grid(
        (float(centre[0] - half), float(centre[1] - half)),
        (float(centre[0] + half), float(centre[1] + half)),
        n,
    )


def _logsumexp(q: np.ndarray, axis: int = -1) -> np.ndarray:
    m = np.max(q, axis=axis, keepdims=True)
    m = np.where(np.isfinite(m), m, 0.0)
    with np.errstate(divide="ignore"):
        out = np.log(np.sum(np.exp(q - m), axis=axis, keepdims=True)) + m
    return np.squeeze(out, axis=axis)


def _next_rewards(reward: np.ndarray, succ: np.ndarray) -> np.ndarray:
    """(..., S, A) reward of the cell each action enters (-inf where not available)."""
    valid = succ >= 0
    return np.where(valid, reward[..., np.where(valid, succ, 0)], -np.inf)


def soft_value_iteration(
    reward: np.ndarray, succ: np.ndarray, goal: np.ndarray, horizon: int, tol: float = 1e-10
) -> np.ndarray:
    """Soft values ``V_G`` (Eqs. 7–8, reward of the state entered; see the module docstring).

    Args:
        reward: (S,) or (K, S) reward of each cell (per goal).
        succ: (S, A) successor table (`Grid.successors`), -1 = unavailable.
        goal: (S,) or (K, S) absorbing goal cells (``V = 0``).
        horizon: number of Bellman sweeps = longest path counted.
        tol: stop early once no value changes by more than this (nats) in a sweep.

    Returns:
        V with the shape of `reward`: ``log Σ_paths exp(Σ r(entered cells))`` over the paths of at
        most `horizon` steps that end at their first goal cell; ``-inf`` where none exists.
    """
    reward = np.asarray(reward, dtype=np.float64)
    goal = np.broadcast_to(np.asarray(goal, dtype=bool), reward.shape)
    valid = succ >= 0
    safe = np.where(valid, succ, 0)
    r_next = _next_rewards(reward, succ)
    v = np.where(goal, 0.0, -np.inf)
    for _ in range(int(horizon)):
        q = np.where(valid, r_next + v[..., safe], -np.inf)
        v_new = np.where(goal, 0.0, _logsumexp(q))
        fin = np.isfinite(v_new)
        if np.array_equal(fin, np.isfinite(v)) and np.all(np.abs(v_new[fin] - v[fin]) < tol):
            v = v_new
            break  # converged: longer paths add less than `tol`
        v = v_new
    return v


def soft_policy(reward: np.ndarray, values: np.ndarray, succ: np.ndarray) -> np.ndarray:
    """``π(a | s) ∝ exp(r(s') + V(s'))`` (Eq. 6), rows normalised over available actions; a cell
    from which no goal is reachable gets the uniform policy. Shape (..., S, A)."""
    valid = succ >= 0
    safe = np.where(valid, succ, 0)
    q = np.where(valid, _next_rewards(reward, succ) + values[..., safe], -np.inf)
    v = _logsumexp(q)
    with np.errstate(invalid="ignore"):
        pi = np.exp(q - v[..., None])
    dead = ~np.isfinite(v)
    uniform = valid / valid.sum(axis=1, keepdims=True)
    return np.where(dead[..., None], uniform, np.nan_to_num(pi, nan=0.0))


def svf_steps(
    policy: np.ndarray, succ: np.ndarray, goal: np.ndarray, start: np.ndarray, n_steps: int
) -> np.ndarray:
    """Policy propagation: (n_steps + 1, S) state distribution at each step from `start` (S,).

    Mass that has entered a goal cell is absorbed (it appears once, then stops), so
    ``D[t + 1].sum() == D[t].sum() - D[t][goal].sum()`` for every t.
    """
    valid = succ >= 0
    s = succ.shape[0]
    out = np.zeros((n_steps + 1, s))
    out[0] = start
    for t in range(n_steps):
        active = out[t] * ~goal
        flow = active[:, None] * policy
        out[t + 1] = np.bincount(succ[valid], weights=flow[valid], minlength=s)
    return out


def expected_svf(
    policy: np.ndarray, succ: np.ndarray, goal: np.ndarray, start: np.ndarray, n_steps: int
) -> np.ndarray:
    """E[μ] (S,): expected visits of each cell over `n_steps` steps (sum of `svf_steps`)."""
    return svf_steps(policy, succ, goal, start, n_steps).sum(axis=0)


def expert_svf(paths: list[np.ndarray], n_states: int) -> np.ndarray:
    """μ_D (S,): visits per demonstration of each cell (each path a cell sequence)."""
    mu = np.zeros(n_states)
    for p in paths:
        np.add.at(mu, p, 1.0)
    return mu / max(len(paths), 1)


def action_steps(paths: list[np.ndarray], succ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(cells, actions) of every step of the cell paths that is one available action (steps
    that are not, e.g. backward jitter, are left out of the expert log-likelihood)."""
    s0s, acts = [], []
    for p in paths:
        if len(p) < 2:
            continue
        match = succ[p[:-1]] == p[1:, None]  # (L-1, A)
        ok = match.any(axis=1)
        s0s.append(p[:-1][ok])
        acts.append(match[ok].argmax(axis=1))
    if not s0s:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return np.concatenate(s0s), np.concatenate(acts)


def goal_cells(
    grid: Grid, goals_xy: np.ndarray, dist_goal: np.ndarray, radius_m: np.ndarray
) -> np.ndarray:
    """(K, S) absorbing goal cells: the cells within `radius_m` (K,) metres of each goal (x, y)
    (`dist_goal` (K, S) are the cell centres' distances, metres), and at least the goal's own
    cell."""
    goal = dist_goal <= radius_m[:, None]
    for g in range(len(goals_xy)):
        goal[g, grid.cell_of(goals_xy[g])] = True
    return goal
