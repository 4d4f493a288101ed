"""MEDIRL: maximum-entropy deep inverse RL for target prediction in handovers (Mitra et al.,
"Enhanced Human-Robot Collaboration with Intent Prediction using Deep Inverse Reinforcement
Learning"; the seed paper ``003``), with LSTM re-tracking (`baselines.retracking`).

The model, equation by equation:

- **MDP** (Sec. III-A): the (x, y) plane cut into an ``n × n`` grid (paper: 30 × 30 over the
  60 × 60 cm workspace; z is ignored, "assumed constant"). By default (``grid_region="reaches"``)
  the grid is the square around the training reaches and the bowls: on `handover` the hand
  starts at x = 0.28 m, 12 cm before the paper's workspace (x ≥ 0.40 m), and the far bowls end at
  x ≈ 0.97 m, so a 60 cm square cannot hold a whole reach; the square is ≈ 78 cm (2.6 cm cells
  instead of 2 cm) and every frame of a reach is a state. ``grid_region="workspace"`` is the
  paper's placement. Deterministic transitions; five forward actions
  `ACTIONS` (up, left, right, up-left, up-right), "forward" = away from the person = +x; an action
  that would leave the grid is not available. Row ``i`` runs along x, column ``j`` along y (+y is
  the person's left when facing +x). Hand positions outside the grid are clamped to the border.
- **Features** (Sec. III-B, Eqs. 3–5), goal-conditioned (one map per target G):
  distance ``f_d = exp(-(|s - s0| + |s - G| - |s0 - G|) / ℓ)`` (Eq. 3: the detour of the path
  through s over the straight start→goal line; ℓ = `detour_scale_m` makes the exponent unitless);
  velocity ``f_v = -(v_des(X_G(s)) - v(s))²`` (Eq. 5) with ``v_des(X) = aX² + bX + c`` (Eq. 4)
  fitted by least squares to hand speed against the distance X to the reach's end point; and the
  squared acceleration ``f_a`` and jerk ``f_j``. For the map used by training and value
  iteration, v(s), a(s), j(s) are kernel-smoothed means of all demonstrations near s (the goal
  enters through X_G(s) and Eq. 3); every feature is min–max normalised over the maps to [0, 1]
  (paper: "(0, 1)"), observed values are clipped to that range.
- **Reward** ``r_G(s) = g(f_G(s), ω)``: a ReLU MLP (paper: 4 hidden layers of 128), output
  ``-softplus`` (our choice: a non-positive reward keeps the sum over paths finite as the horizon
  grows; the paper does not say).
- **Training** (Eqs. 1–2, Wulfmeier et al. 2015): gradient ascent on
  ``log P(D | r) + log P(ω)`` with ``∂L/∂r = μ_D - E[μ]`` (expert minus expected state
  visitation frequencies) back-propagated through g; ``log P(ω)`` is a Gaussian prior = weight
  decay. E[μ] by soft value iteration (Eqs. 7–8) and policy propagation (Eq. 6).
- **Soft values** (Eqs. 6–8). Eq. 7 as converted reads ``V(s) = softmax_a {r(s) + Q(s, a)}``;
  we use the reward of the state *entered*, ``Q_G(s, a) = r_G(s') + V_G(s')``,
  ``V_G(s) = log Σ_a exp Q_G(s, a)``, ``π_G(a | s) = exp(Q_G(s, a) - V_G(s))``, because with it
  ``Π_i π_G(a_i | s_i)`` telescopes to exactly Eq. 9, ``exp(Σ_{i=2..m} r_G(s_i) + V_G(s_m) -
  V_G(s_1))``. Goal cells (within `goal_radius_m` of the target) are absorbing with
  ``V_G = 0``; every other cell starts at ``-inf`` (Algorithm 1's "Initialize V_G = 0" read as
  Ziebart et al.'s goal initialisation) and `horizon` Bellman sweeps give the log-sum over all
  paths of at most `horizon` steps into the goal.
- **Prediction** (Eqs. 9–10, Algorithm 1): per frame the hand's cell is found and only the new
  step's terms are added to a running sum per goal, so an update is O(1) in the frames seen;
  ``log p(G | ψ) = log p(G) + Σ r_G(s_i) + V_G(s_m) - V_G(s_1)`` up to a constant, the sum over
  the cells entered (map rewards; this is exactly Σ log π_G, Eq. 9). With
  ``online_features="observed"`` (default; our reading, not spelled out in the paper) every frame
  also adds ``r_G(s_t; observed) - r_G(s_t; map)``, the reward of the cell with the hand's own
  speed, acceleration and jerk minus its map reward: the paper's expert data carry "velocity,
  acceleration and jerk data at each time instant", and in a cell-only MDP the velocity feature
  can reach the prediction only this way. ``"map"`` leaves it out. Frames before the hand enters
  the grid give no state (the belief stays the prior). The partial path is read as the MDP
  reads it (`forward_projection`): a cell behind the previous one along x keeps the previous row,
  so tracking jitter backwards is no progress rather than a step no action explains (training
  paths are read the same way). Goals are absorbing in prediction as in training
  (`stop_at_goal`): once the path has entered G's goal cells, ``p(ψ | G)`` is that of the path up
  to there with ``V_G = 0``, and the hand settling in the bowl adds nothing for G (without it the
  frames in a near bowl kept charging that bowl and the far bowl behind it alike, and the
  accuracy fell at the end of the reach). A path that leaves G's goal cells again is none of
  G's absorbing paths; it is then scored as if G did not absorb (`goal_exit`).
- **Forecast**: the most likely path under ``π_{G_pred}`` from the current cell to the goal (the
  paper: "future hand trajectory ... obtained from π_{G_pred}"), in `Belief.forecast`, scored by
  `forecast_dtw_cost` against the true remainder (Fig. 3a).

Units: metres, seconds; world frame z-up.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from scipy.ndimage import gaussian_filter1d

from baselines.base import Belief, Frame, Predictor, PredictorConfig, normalize_log, register
from baselines.features import fill_gaps
from baselines.retracking import (
    KinematicsWindow,
    Retracker,
    offline_clean,
    path_kinematics,
    train_lstm,
)
from human_models import Layout, ReachDataset

#: The five forward actions (Sec. III-A): name, row step (+x), column step (+y = left).
ACTIONS: tuple[tuple[str, int, int], ...] = (
    ("up", 1, 0),
    ("left", 0, 1),
    ("right", 0, -1),
    ("up-left", 1, 1),
    ("up-right", 1, -1),
)
N_FEATURES = 4  # distance, velocity, acceleration, jerk (Sec. III-B)
OnlineFeatures = Literal["observed", "map"]
ONLINE_FEATURES: tuple[str, ...] = ("observed", "map")
GoalExit = Literal["rescore", "keep"]
GOAL_EXITS: tuple[str, ...] = ("rescore", "keep")
GridRegion = Literal["reaches", "workspace"]
GRID_REGIONS: tuple[str, ...] = ("reaches", "workspace")


# -- the grid MDP ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Grid:
    """An ``n × n`` grid over the rectangle `low_xy`–`high_xy` (metres, world x, y).

    Cell ``s = i · n + j``: row ``i`` along x (forward), column ``j`` along y.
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


def reach_grid(paths: list[np.ndarray], layout: Layout, n: int, margin_m: float) -> Grid:
    """The smallest square ``n × n`` grid (square cells, as the paper's 2 cm ones) centred on the
    box holding the 0.5–99.5 % percentiles of the points of `paths` (each (T, >=2), metres) and
    the target discs, grown by `margin_m` on each side (points outside are clamped)."""
    pts = np.vstack([np.asarray(p, dtype=np.float64)[:, :2] for p in paths])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    tg = np.asarray(layout.targets, dtype=np.float64)[:, :2]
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


def _action_steps(paths: list[np.ndarray], succ: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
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


# -- features ------------------------------------------------------------------------------------


def fit_desired_velocity(dist_to_end_m: np.ndarray, speed_mps: np.ndarray) -> np.ndarray:
    """(a, b, c) of Eq. 4, ``v_des(X) = aX² + bX + c``, by least squares (paper Table I: the
    quadratic fits best)."""
    return np.polyfit(np.asarray(dist_to_end_m), np.asarray(speed_mps), 2)


def kernel_map(
    centers: np.ndarray, points: np.ndarray, values: np.ndarray, bandwidth_m: float
) -> np.ndarray:
    """(S,) Nadaraya–Watson mean of `values` (N,) at points (N, 2), evaluated at cell centres
    (S, 2) with a Gaussian kernel; far from all points it tends to the nearest point's value."""
    d2 = ((centers[:, None, :] - points[None, :, :]) ** 2).sum(-1)
    logw = -d2 / (2.0 * bandwidth_m**2)
    logw -= logw.max(axis=1, keepdims=True)
    w = np.exp(logw)
    return (w @ values) / w.sum(axis=1)


def detour_feature(
    centers: np.ndarray, start_xy: np.ndarray, goals_xy: np.ndarray, scale_m: float
) -> np.ndarray:
    """(K, S) Eq. 3, ``exp(-(|s - s0| + |s - G| - |s0 - G|) / scale_m)``."""
    d0 = np.linalg.norm(centers - start_xy, axis=1)[None, :]
    dg = np.linalg.norm(centers[None, :, :] - goals_xy[:, None, :], axis=2)
    straight = np.linalg.norm(goals_xy - start_xy, axis=1)[:, None]
    return np.exp(-(d0 + dg - straight) / scale_m)


def _normalize(raw: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.clip((raw - lo) / np.maximum(hi - lo, 1e-12), 0.0, 1.0)


# -- the reward network ------------------------------------------------------------------------


def _build_reward_net(hidden: tuple[int, ...]) -> Any:
    import torch
    from torch import nn

    layers: list[nn.Module] = []
    width = N_FEATURES
    for h in hidden:
        layers += [nn.Linear(width, h), nn.ReLU()]
        width = h
    out = nn.Linear(width, 1)
    layers.append(out)
    net = nn.Sequential(*layers).double()
    with torch.no_grad():
        # start with r = -softplus(2) ≈ -2.1 per step: the sum over paths converges from the
        # first iteration (5 actions × e^-2.1 < 1)
        out.bias.fill_(2.0)
        out.weight.mul_(0.1)
    return net


def reward_forward(weights: list[np.ndarray], feats: np.ndarray) -> np.ndarray:
    """The reward MLP in numpy: features (..., 4) in [0, 1] → reward (...) ≤ 0."""
    x = feats
    n = len(weights) // 2
    for k in range(n):
        x = x @ weights[2 * k].T + weights[2 * k + 1]
        if k < n - 1:
            x = np.maximum(x, 0.0)
    return -np.logaddexp(0.0, x[..., 0])


# -- config and predictor ------------------------------------------------------------------------


@dataclass(frozen=True)
class MedirlConfig(PredictorConfig):
    """MEDIRL options. Paper values (Mitra et al.) are noted where the CPU default differs.

    Attributes:
        grid_size: cells per side (paper Sec. III-A: 30 × 30 over the 60 × 60 cm workspace).
            Over the larger ``"reaches"`` region of `handover` (≈ 78 cm) 30 cells are 2.6 cm;
            39 gives the paper's 2 cm cells: at 50 % of the distance (10 folds,
            scripts/experiments_medirl.py) clean 79 % against 74, kinect30 72 against 70,
            mediapipe30 64 against 64, for 1.7 × the fit time; 30 stays the default.
        grid_region: where the grid lies when `grid_low_xy` / `grid_high_xy` are not given.
            ``"reaches"`` (default): the smallest square, centred on the bounding box of the
            training reaches (re-tracked, every frame) and the target discs plus a margin of
            `grid_margin_m`, so that a reach is in the MDP from its first frame. ``"workspace"``:
            the layout's workspace x, y (the paper's 60 × 60 cm; on `handover` the hand starts
            at x = 0.28 m, outside it, and the first ~20 % of every reach would have no state).
            Labels are not used for the region; it is fixed at `fit` and saved.
        grid_margin_m: margin of the ``"reaches"`` region around the data (metres).
        grid_low_xy, grid_high_xy: explicit grid bounds in metres (override `grid_region`).
        hidden: reward-net hidden widths (paper Sec. III-A: 4 layers of 128, ReLU).
        irl_iterations: MEDIRL gradient steps (paper: not stated; CPU-sized).
        lr: Adam learning rate of the reward net.
        weight_decay: L2 on ω, the Gaussian prior log P(ω) of Eq. 1.
        horizon: soft value iteration sweeps and propagation steps (None: 2 · grid_size).
        goal_radius_m: cells within this distance of a target are its absorbing goal (at least
            the target's own cell); None: the layout's target radius (the 14 cm bowls).
        detour_scale_m: ℓ of the distance feature (Eq. 3 as printed has no scale).
        kernel_bandwidth_m: smoothing of the velocity / acceleration / jerk maps.
        kin_window: frames of the causal cubic fit for velocity, acceleration and jerk.
        unreachable_penalty: nats below the lowest finite soft value given to cells from which a
            goal cannot be reached (forward-only motion past it).
        online_features: reward of observed cells from the hand's own kinematics ("observed") or
            from the learned map ("map"); see the module docstring.
        expert_smoothing_frames: σ (frames) of a Gaussian smoothing of the re-tracked training
            reaches before they become expert data (0 = off, the paper's re-tracked motion as
            is); offline, so it may look ahead.
        forward_projection: read hand paths (training and streamed) as forward-only state
            sequences: a cell behind the previous one along x keeps the previous row
            (`Grid.forward_cell`), so every step is one of the five actions or a lateral run;
            off: backward steps are kept as they are (no action of the MDP explains them).
        stop_at_goal: goals are absorbing in prediction too: once the path enters G's goal
            cells, ``p(ψ | G)`` is that of the path up to there (Eq. 9 with ``V_G(s_m) = 0``)
            and later frames (the hand settling in the bowl) add nothing for G; off: every
            frame adds its reward for every goal.
        goal_exit: with `stop_at_goal`, a path that leaves G's goal cells again (the hand
            passing over a near bowl on its way to a far one) is none of G's absorbing paths;
            ``"rescore"`` (default) then scores it as if G did not absorb (every cell charged,
            ``V_G`` of the current cell, which lies past the goal: the floor), ``"keep"``
            keeps the likelihood frozen at the entry (measured on `handover`, clean tracking,
            4 folds × 20 reaches, re-tracking on: 97 % against 91 % at the end of the reach,
            95 % against 90 % at 80 %; identical up to 60 %).
        retracking: run the re-tracking module on streamed frames (off: measurements pass
            through, dropout frames are skipped). Fitting always re-tracks the training reaches
            (paper Sec. V: the reward is learned from re-tracked motion in all cases).
        lstm_hidden, lstm_layers: re-tracking LSTM (paper Sec. III-C: 3 layers of 500).
        lstm_encoder: width of its linear encoder (paper: not stated).
        lstm_epochs, lstm_lr, lstm_noise_m: its full-batch training (noise added to inputs).
        retrack_base_window: positions of the linear extrapolation the LSTM predicts a residual
            against (2 = constant velocity; 5 measured best on handover: re-tracked RMS error
            32 mm against 36 mm raw with mediapipe30, 36 mm with window 2).
        blend: weight of the measurement in the fused position (1 = measurement only).
        spike_threshold_m: a measurement this far from the LSTM prediction is a spike.
        max_rejections: spikes rejected in a row before the tracker is trusted again.
        forecast: put the forecast of the rest of the reach into `Belief.forecast`.
        seed: seed of all training randomness.
        progress: tqdm progress bars during `fit`.
    """

    grid_size: int = 30  # paper Sec. III-A
    grid_region: GridRegion = "reaches"
    grid_margin_m: float = 0.02
    grid_low_xy: tuple[float, float] | None = None
    grid_high_xy: tuple[float, float] | None = None
    hidden: tuple[int, ...] = (128, 128, 128, 128)  # paper Sec. III-A
    irl_iterations: int = 60  # CPU-sized; the paper does not state its count
    lr: float = 1e-2
    weight_decay: float = 1e-4
    horizon: int | None = None
    goal_radius_m: float | None = None
    detour_scale_m: float = 0.05
    kernel_bandwidth_m: float = 0.03
    kin_window: int = 7
    unreachable_penalty: float = 20.0
    online_features: OnlineFeatures = "observed"
    goal_exit: GoalExit = "rescore"
    expert_smoothing_frames: float = 0.0
    forward_projection: bool = True
    stop_at_goal: bool = True
    retracking: bool = True
    lstm_hidden: int = 64  # paper Sec. III-C: 500
    lstm_layers: int = 1  # paper Sec. III-C: 3
    lstm_encoder: int = 32
    lstm_epochs: int = 40
    lstm_lr: float = 3e-3
    lstm_noise_m: float = 0.005
    retrack_base_window: int = 5
    blend: float = 0.5
    spike_threshold_m: float = 0.08
    max_rejections: int = 3
    forecast: bool = True
    seed: int = 0
    progress: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "hidden", tuple(int(h) for h in self.hidden))
        for name in ("grid_low_xy", "grid_high_xy"):
            v = getattr(self, name)
            if v is not None:
                if len(v) != 2:
                    raise ValueError(f"{name} must be (x, y) in metres, got {v!r}")
                object.__setattr__(self, name, (float(v[0]), float(v[1])))
        if (self.grid_low_xy is None) != (self.grid_high_xy is None):
            raise ValueError("give both grid_low_xy and grid_high_xy, or neither")
        if self.grid_size < 2:
            raise ValueError(f"grid_size must be >= 2, got {self.grid_size}")
        if not self.hidden or min(self.hidden) < 1:
            raise ValueError(f"hidden must be non-empty positive widths, got {self.hidden}")
        if self.goal_exit not in GOAL_EXITS:
            raise ValueError(f"goal_exit must be one of {GOAL_EXITS}, got {self.goal_exit!r}")
        if self.grid_region not in GRID_REGIONS:
            raise ValueError(f"grid_region must be one of {GRID_REGIONS}, got {self.grid_region!r}")
        if not self.grid_margin_m >= 0:
            raise ValueError(f"grid_margin_m must be >= 0, got {self.grid_margin_m}")
        if self.online_features not in ONLINE_FEATURES:
            raise ValueError(
                f"online_features must be one of {ONLINE_FEATURES}, got {self.online_features!r}"
            )
        for name in ("irl_iterations", "lstm_epochs"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")
        if self.horizon is not None and self.horizon < 1:
            raise ValueError(f"horizon must be >= 1 or None, got {self.horizon}")
        if not self.expert_smoothing_frames >= 0:
            raise ValueError(
                f"expert_smoothing_frames must be >= 0, got {self.expert_smoothing_frames}"
            )
        if self.retrack_base_window < 2:
            raise ValueError(
                f"retrack_base_window must be >= 2 (a line), got {self.retrack_base_window}"
            )
        if self.kin_window < 4:
            raise ValueError(f"kin_window must be >= 4 (cubic fit), got {self.kin_window}")
        if self.goal_radius_m is not None and not self.goal_radius_m > 0:
            raise ValueError(f"goal_radius_m must be > 0 or None, got {self.goal_radius_m}")
        for name in ("lr", "detour_scale_m", "kernel_bandwidth_m", "lstm_lr"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0.0 < self.blend <= 1.0:
            raise ValueError(f"blend must be in (0, 1], got {self.blend}")
        if self.lstm_hidden < 1 or self.lstm_layers < 1 or self.lstm_encoder < 1:
            raise ValueError("lstm_hidden, lstm_layers and lstm_encoder must be >= 1")

    @property
    def n_sweeps(self) -> int:
        return self.horizon if self.horizon is not None else 2 * self.grid_size


@register
class MedirlPredictor(Predictor):
    """MEDIRL target prediction with re-tracking (see the module docstring).

    `fit` trains the re-tracking LSTM, re-tracks the training reaches, builds the per-goal
    feature maps, learns the reward by MEDIRL and precomputes per goal the soft values, the
    map rewards and the most likely next cell. `update` then re-tracks the frame, maps the hand
    to a cell and adds one step's reward per goal (O(1) in the frames seen).
    """

    name: ClassVar[str] = "medirl"
    config_cls: ClassVar[type[PredictorConfig]] = MedirlConfig
    #: checkpoints written before goal-exit rescoring existed kept the entry likelihood
    legacy_defaults: ClassVar[dict[str, Any]] = {"goal_exit": "keep"}
    config: MedirlConfig

    def __init__(self, config: MedirlConfig | None = None, **kwargs: Any) -> None:
        super().__init__(config, **kwargs)
        self._fitted: dict[str, Any] | None = None
        self.history: dict[str, list[float]] = {}

    @classmethod
    def tiny_config(cls) -> dict[str, Any]:
        """Options of a very small, fast model (contract tests)."""
        return {
            "grid_size": 8,
            "hidden": (16, 16),
            "irl_iterations": 5,
            "lstm_hidden": 8,
            "lstm_encoder": 8,
            "lstm_epochs": 3,
            "kin_window": 4,
            "progress": False,
        }

    # -- fitting -----------------------------------------------------------------------------
    def _grid(self, layout: Layout, paths: list[np.ndarray]) -> Grid:
        """The grid (see `MedirlConfig.grid_region`); `paths` are the training hand paths
        (each (T, >=2), metres, finite rows)."""
        cfg = self.config
        if cfg.grid_low_xy is not None and cfg.grid_high_xy is not None:
            return Grid(cfg.grid_low_xy, cfg.grid_high_xy, cfg.grid_size)
        if cfg.grid_region == "workspace":
            lo = (float(layout.workspace_low[0]), float(layout.workspace_low[1]))
            hi = (float(layout.workspace_high[0]), float(layout.workspace_high[1]))
            return Grid(lo, hi, cfg.grid_size)
        return reach_grid(paths, layout, cfg.grid_size, cfg.grid_margin_m)

    def fit(self, dataset: ReachDataset) -> MedirlPredictor:
        """Train on `dataset` (hand paths, targets); returns self."""
        import torch

        cfg = self.config
        layout = dataset.layout
        trajs = [tr for tr in dataset if int(np.all(np.isfinite(tr.hand), axis=1).sum()) >= 3]
        if not trajs:
            raise ValueError("MEDIRL needs training reaches with at least 3 finite hand frames")
        rate = float(np.median([tr.rate_hz for tr in trajs]))
        dt = 1.0 / rate
        k = layout.n_targets
        goals_xy = layout.targets[:, :2]
        # 1-2. the re-tracking LSTM learns one-step prediction from smoothed training reaches
        refs = [offline_clean(tr.hand) for tr in trajs]
        lstm_w, lstm_loss = train_lstm(
            refs,
            hidden=cfg.lstm_hidden,
            layers=cfg.lstm_layers,
            encoder=cfg.lstm_encoder,
            epochs=cfg.lstm_epochs,
            lr=cfg.lstm_lr,
            noise_m=cfg.lstm_noise_m,
            seed=cfg.seed,
            progress=cfg.progress,
            base_window=cfg.retrack_base_window,
        )
        # 3. expert data = re-tracked training reaches (paper Sec. III, Fig. 1 and Sec. V)
        rt = self._make_retracker(lstm_w, enabled=True)
        expert = [fill_gaps(rt.run(tr.hand), min_valid=1)[:, :2] for tr in trajs]
        if cfg.expert_smoothing_frames > 0:  # offline, training only (not in the paper)
            expert = [
                gaussian_filter1d(p, cfg.expert_smoothing_frames, axis=0, mode="nearest")
                for p in expert
            ]
        labels = np.array([tr.target for tr in trajs])
        grid = self._grid(layout, expert)
        centers = grid.centers()
        # 4. per-frame kinematics with the same causal estimator as streaming
        pts, speed, acc2, jerk2, x_end = [], [], [], [], []
        for p in expert:
            ok, v, a, j = path_kinematics(p, cfg.kin_window, dt)
            pts.append(p[ok])
            speed.append(np.linalg.norm(v[ok], axis=1))
            acc2.append((a[ok] ** 2).sum(1))
            jerk2.append((j[ok] ** 2).sum(1))
            x_end.append(np.linalg.norm(p[ok] - p[-1], axis=1))
        pts_a, speed_a, acc2_a = np.vstack(pts), np.concatenate(speed), np.concatenate(acc2)
        jerk2_a, x_end_a = np.concatenate(jerk2), np.concatenate(x_end)
        if len(speed_a) < 3:
            raise ValueError(
                f"too few frames for kin_window={cfg.kin_window}: use longer reaches or a "
                "smaller kin_window"
            )
        # 5. Eq. 4: desired speed against the distance to the end point
        vdes = fit_desired_velocity(x_end_a, speed_a)
        # 6. v(s), a(s), j(s) of Eq. 5 and Sec. III-B: kernel means of all demonstrations near
        # s (goal-agnostic: the goal enters through X_G(s) in Eq. 5 and through Eq. 3)
        maps = np.stack(
            [
                kernel_map(centers, pts_a, vals, cfg.kernel_bandwidth_m)[None].repeat(k, 0)
                for vals in (speed_a, acc2_a, jerk2_a)
            ]
        )
        start_xy = np.mean([p[0] for p in expert], axis=0)
        dist_goal = np.linalg.norm(centers[None] - goals_xy[:, None], axis=2)  # (K, S)
        raw = np.zeros((k, grid.n_states, N_FEATURES))
        raw[..., 0] = detour_feature(centers, start_xy, goals_xy, cfg.detour_scale_m)
        raw[..., 1] = -((np.polyval(vdes, dist_goal) - maps[0]) ** 2)  # Eq. 5
        raw[..., 2] = maps[1]
        raw[..., 3] = maps[2]
        # min-max normalisation over the maps; observed per-frame values are clipped to it
        lo = raw.reshape(-1, N_FEATURES).min(axis=0)
        hi = raw.reshape(-1, N_FEATURES).max(axis=0)
        feats = _normalize(raw, lo, hi)
        # goals and expert state sequences
        radius = (
            np.asarray(layout.target_radius_m, dtype=np.float64)
            if cfg.goal_radius_m is None
            else np.full(k, cfg.goal_radius_m)
        )
        goal = dist_goal <= radius[:, None]
        for g in range(k):
            goal[g, grid.cell_of(goals_xy[g])] = True
        succ = grid.successors()
        # the MDP covers the workspace only: a demonstration's states start where it enters
        paths: list[list[np.ndarray]] = [[] for _ in range(k)]
        for p, g in zip(expert, labels, strict=True):
            inside = np.flatnonzero([grid.contains(q) for q in p])
            if inside.size:
                paths[g].append(
                    grid.path_cells(p[inside[0] :], goal[g], forward=cfg.forward_projection)
                )
        mu_d = np.stack([expert_svf(pp, grid.n_states) for pp in paths])
        starts = np.zeros((k, grid.n_states))
        for g in range(k):
            for p in paths[g]:
                starts[g, p[0]] += 1.0
            starts[g] /= max(len(paths[g]), 1)
        has_demo = np.array([len(pp) > 0 for pp in paths])
        steps = [_action_steps(pp, succ) for pp in paths]
        # 7. MEDIRL (Eq. 2): ∂L/∂r = μ_D - E[μ], back-propagated through the reward net
        torch.manual_seed(cfg.seed)
        net = _build_reward_net(cfg.hidden)
        opt = torch.optim.Adam(net.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
        x = torch.from_numpy(feats.reshape(-1, N_FEATURES))
        hist: dict[str, list[float]] = {"svf_l1": [], "expert_loglik": [], "lstm_loss": lstm_loss}
        it: Any = range(cfg.irl_iterations)
        if cfg.progress:
            from tqdm.auto import tqdm

            it = tqdm(it, desc="MEDIRL", leave=False)
        for _ in it:
            r_t = -torch.nn.functional.softplus(net(x)[:, 0]).reshape(k, grid.n_states)
            r = r_t.detach().numpy()
            grad, l1, ll = self._irl_gradient(
                r, succ, goal, starts, mu_d, paths, steps, has_demo, cfg.n_sweeps
            )
            hist["svf_l1"].append(l1)
            hist["expert_loglik"].append(ll)
            loss = -(torch.from_numpy(grad) * r_t).sum() / max(int(has_demo.sum()), 1)
            opt.zero_grad()
            loss.backward()
            opt.step()
        weights = [p.detach().numpy().astype(np.float64).copy() for p in net.parameters()]
        r = reward_forward(weights, feats)
        _, l1, ll = self._irl_gradient(
            r, succ, goal, starts, mu_d, paths, steps, has_demo, cfg.n_sweeps
        )
        hist["svf_l1"].append(l1)
        hist["expert_loglik"].append(ll)
        # 8. precompute per goal: soft values (floored), most likely next cell
        values = soft_value_iteration(r, succ, goal, cfg.n_sweeps)
        finite = np.isfinite(values)
        floor = float(values[finite].min()) - cfg.unreachable_penalty
        values = np.where(finite, values, floor)
        pi = soft_policy(r, values, succ)
        best_next = np.where(
            goal,
            -1,
            np.take_along_axis(np.broadcast_to(succ, pi.shape), pi.argmax(-1)[..., None], axis=-1)[
                ..., 0
            ],
        )
        self._fitted = {
            "grid_low": np.asarray(grid.low_xy, dtype=np.float64),
            "grid_high": np.asarray(grid.high_xy, dtype=np.float64),
            "rate_hz": rate,
            "goals": np.asarray(layout.targets, dtype=np.float64),
            "start_xy": start_xy,
            "vdes": vdes,
            "feat_lo": lo,
            "feat_hi": hi,
            "features": feats,
            "dist_goal": dist_goal,
            "goal": goal,
            "reward": r,
            "values": values,
            "best_next": best_next.astype(np.int64),
            "reward_net": weights,
            "lstm": lstm_w,
        }
        self.history = hist
        self.fitted_layout = layout
        self._prepare()
        return self

    @staticmethod
    def _irl_gradient(
        r: np.ndarray,
        succ: np.ndarray,
        goal: np.ndarray,
        starts: np.ndarray,
        mu_d: np.ndarray,
        paths: list[list[np.ndarray]],
        steps: list[tuple[np.ndarray, np.ndarray]],
        has_demo: np.ndarray,
        horizon: int,
    ) -> tuple[np.ndarray, float, float]:
        """(μ_D - E[μ] per goal (K, S), summed |μ_D - E[μ]|, mean expert log-likelihood
        Σ log π(a | s) per demonstration over its single-action steps)."""
        v = soft_value_iteration(r, succ, goal, horizon)
        pi = soft_policy(r, v, succ)
        grad = np.zeros_like(r)
        ll, n_demo = 0.0, 0
        for g in np.flatnonzero(has_demo):
            mu = expected_svf(pi[g], succ, goal[g], starts[g], horizon)
            grad[g] = mu_d[g] - mu
            s0, a = steps[g]
            ll += float(np.log(np.maximum(pi[g, s0, a], 1e-300)).sum())
            n_demo += len(paths[g])
        return grad, float(np.abs(grad).sum()), ll / max(n_demo, 1)

    # -- streaming ---------------------------------------------------------------------------
    def _make_retracker(self, lstm_w: dict[str, np.ndarray], *, enabled: bool) -> Retracker:
        cfg = self.config
        return Retracker(
            lstm_w,
            blend=cfg.blend,
            spike_threshold_m=cfg.spike_threshold_m,
            max_rejections=cfg.max_rejections,
            enabled=enabled,
            base_window=cfg.retrack_base_window,
        )

    def retracker(self) -> Retracker:
        """A fresh re-tracking module with the fitted LSTM and this config's fusion options
        (enabled whatever `retracking` says), e.g. to re-track whole paths offline."""
        return self._make_retracker(self._require_fit()["lstm"], enabled=True)

    def _prepare(self) -> None:
        """Derived streaming objects from the fitted state."""
        f = self._require_fit()
        self._grid_obj = Grid(
            (float(f["grid_low"][0]), float(f["grid_low"][1])),
            (float(f["grid_high"][0]), float(f["grid_high"][1])),
            self.config.grid_size,
        )
        self._centers = self._grid_obj.centers()
        self._retracker = self._make_retracker(f["lstm"], enabled=self.config.retracking)
        self._kin = KinematicsWindow(self.config.kin_window, 1.0 / float(f["rate_hz"]))
        self._reset_stream()

    def _require_fit(self) -> dict[str, Any]:
        if self._fitted is None:
            raise RuntimeError("MedirlPredictor: call fit(dataset) (or load a checkpoint) first")
        return self._fitted

    def _reset_stream(self) -> None:
        self._c0: int | None = None
        self._c: int | None = None
        k = self._fitted["values"].shape[0] if self._fitted else 0
        self._sum_r = np.zeros(k)
        #: the same sum with no goal absorbing (every cell entered, every frame's correction)
        self._sum_all = np.zeros(k)
        #: goals whose absorbing goal cells the path has entered (their Eq. 9 sum is complete)
        self._arrived = np.zeros(k, dtype=bool)
        self._last_p: np.ndarray | None = None
        self._kin_now: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def reset(
        self, layout: Layout, *, start: int | None = None, prior: np.ndarray | None = None
    ) -> None:
        super().reset(layout, start=start, prior=prior)
        self._require_fit()
        self._retracker.reset()
        self._kin.reset()
        self._reset_stream()
        with np.errstate(divide="ignore"):
            self._log_prior = (
                np.zeros(layout.n_targets) if self._prior is None else np.log(self._prior)
            )

    def observed_reward(self, cell: int, speed_mps: float, acc2: float, jerk2: float) -> np.ndarray:
        """(K,) reward of `cell` for each goal with the hand's own speed (m/s), squared
        acceleration (m²/s⁴) and squared jerk (m²/s⁶) in the features."""
        f = self._require_fit()
        k = f["values"].shape[0]
        raw = np.zeros((k, N_FEATURES))  # column 0 is taken from the (normalised) map below
        raw[:, 1] = -((np.polyval(f["vdes"], f["dist_goal"][:, cell]) - speed_mps) ** 2)
        raw[:, 2] = acc2
        raw[:, 3] = jerk2
        feats = _normalize(raw, f["feat_lo"], f["feat_hi"])
        feats[:, 0] = f["features"][:, cell, 0]
        return reward_forward(f["reward_net"], feats)

    def update(self, frame: Frame) -> Belief:
        """Re-track the frame, move to its cell, add the step's reward (Eq. 9), Bayes (Eq. 10)."""
        f = self._require_fit()
        if self.layout is None:
            raise RuntimeError("MedirlPredictor: call reset(layout) before update()")
        hand = np.asarray(frame.hand, dtype=np.float64)
        if self.config.retracking:
            p = self._retracker.step(hand)
        else:
            p = hand if bool(np.all(np.isfinite(hand))) else None  # dropout: skip the frame
        if p is None:
            return self._belief()
        self._last_p = p
        self._kin_now = self._kin.push(p[:2])
        if self._c0 is None and not self._grid_obj.contains(p):
            return self._belief()  # not yet in the workspace: no MDP state, the prior holds
        c = self._grid_obj.cell_of(p)
        if self.config.forward_projection:
            c = self._grid_obj.forward_cell(c, self._c)
        if self._c0 is None:
            self._c0 = self._c = c
            if self.config.stop_at_goal:
                self._arrived |= f["goal"][:, c]
            return self._belief()
        active = ~self._arrived
        if c != self._c:  # Eq. 9: the reward of every state entered (cells crossed too)
            for m in self._grid_obj.line(self._c, c):
                live = ~self._arrived
                self._sum_r[live] += f["reward"][live, m]
                self._sum_all += f["reward"][:, m]
                if self.config.stop_at_goal:
                    self._arrived |= f["goal"][:, m]  # absorbing: G's path ends here
            self._c = c
        if self.config.online_features == "observed" and self._kin_now is not None:
            # every frame (30 Hz, the paper's "velocity, acceleration and jerk data at each
            # time instant") corrects its state's map reward to the reward of the hand's own
            # features: Σ_frames [r_G(s_t; observed) - r_G(s_t; map)]
            v, a, j = self._kin_now
            obs = self.observed_reward(c, float(np.hypot(v[0], v[1])), float(a @ a), float(j @ j))
            live = active & (~self._arrived | f["goal"][:, c])
            self._sum_r[live] += obs[live] - f["reward"][live, c]
            self._sum_all += obs - f["reward"][:, c]
        return self._belief()

    def log_likelihood(self) -> np.ndarray:
        """(K,) ``log p(ψ | G) = Σ_{i≥2} r_G(s_i) + V_G(s_m) - V_G(s_1)`` (Eq. 9) so far."""
        f = self._require_fit()
        if self._c0 is None or self._c is None:
            return np.zeros(f["values"].shape[0])
        v = f["values"]
        v_m = np.where(self._arrived, 0.0, v[:, self._c])  # V_G = 0 in G's goal cells
        ll = self._sum_r + v_m - v[:, self._c0]
        if self.config.stop_at_goal and self.config.goal_exit == "rescore":
            # a path that has left G's goal cells again is none of G's (absorbing) paths:
            # score it as if G did not absorb (its cells charged, V_G of the current cell)
            left = self._arrived & ~f["goal"][:, self._c]
            ll = np.where(left, self._sum_all + v[:, self._c] - v[:, self._c0], ll)
        return ll

    def _belief(self) -> Belief:
        probs = normalize_log(self._log_prior + self.log_likelihood())
        fc = None
        if self.config.forecast and self._c is not None and self._last_p is not None:
            fc = self.forecast(int(np.argmax(probs)))
        return Belief(probs=probs, forecast=fc)

    def forecast(self, goal: int) -> np.ndarray:
        """(F, 3) future hand positions (m): the most likely cell path under π_goal from the
        current cell into the goal, then the target; z goes linearly from the current hand
        height to the target's."""
        f = self._require_fit()
        assert self._c is not None and self._last_p is not None
        nxt = f["best_next"][goal]
        cells: list[int] = []
        c = self._c
        for _ in range(self.config.n_sweeps):
            c = int(nxt[c])
            if c < 0:
                break
            cells.append(c)
        target = f["goals"][goal]
        xy = np.vstack([self._centers[cells], target[None, :2]]) if cells else target[None, :2]
        z = np.linspace(self._last_p[2], target[2], len(xy) + 1)[1:]
        return np.column_stack([xy, z])

    def stream_state_size(self) -> int:
        """Number of numbers held by the streaming state (constant in the frames seen)."""
        rt = self._retracker
        n = 3 * self._sum_r.size + 2 + 3 * len(self._kin) * 2
        n += (
            rt.net.h.size
            + rt.net.c.size
            + 3 * sum(x is not None for x in (rt.p, rt.p_prev, rt.p_start, rt.pred_next))
        )
        return int(n)

    # -- state ----------------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        f = self._require_fit()
        return {**f, "history": {k: [float(x) for x in v] for k, v in self.history.items()}}

    def set_state(self, state: dict[str, Any]) -> None:
        state = dict(state)
        history = state.pop("history", {})
        need = {"grid_low", "grid_high", "values", "reward", "reward_net", "lstm", "features"}
        missing = need - set(state)
        if missing:
            raise ValueError(f"MEDIRL state lacks {sorted(missing)}")
        out: dict[str, Any] = {}
        for key, v in state.items():
            if key == "reward_net":
                out[key] = [np.asarray(w, dtype=np.float64) for w in v]
            elif key == "lstm":
                out[key] = {n: np.asarray(w, dtype=np.float64) for n, w in v.items()}
            elif key == "rate_hz":
                out[key] = float(v)
            else:
                out[key] = np.asarray(v)
        s = self.config.grid_size**2
        if out["values"].shape[-1] != s:
            raise ValueError(
                f"state has {out['values'].shape[-1]} cells but grid_size={self.config.grid_size}"
            )
        self._fitted = out
        self.history = {k: list(v) for k, v in history.items()}
        self._prepare()


# -- evaluation helpers (the paper's Sec. V metrics) --------------------------------------------


def distance_fraction(hand_true: np.ndarray) -> np.ndarray:
    """(T,) fraction of the straight start→end distance covered at each frame: the projection
    of ``p_t - p_0`` on the unit start→end direction over ``|p_end - p_0|``, running maximum,
    clipped to [0, 1] (the paper's "fraction of task completed", Sec. V)."""
    h = fill_gaps(hand_true, min_valid=1)
    d = h[-1] - h[0]
    length = float(np.linalg.norm(d))
    if length <= 0:
        return np.ones(len(h))
    frac = (h - h[0]) @ d / length**2
    return np.clip(np.maximum.accumulate(frac), 0.0, 1.0)


def forecast_dtw_cost(forecast: np.ndarray, truth: np.ndarray) -> float:
    """Mean Euclidean distance (m) along the optimal DTW alignment of a forecast (F, 3) and the
    true remainder (R, 3): the summed Euclidean cost of the best warping path over its length
    (the paper's Fig. 3a uses DTW with Euclidean distance; `baselines.dtw` does the alignment)."""
    from baselines.dtw import backtrack, dtw_accumulated, sqeuclidean_cost

    a = np.asarray(forecast, dtype=np.float64)
    b = np.asarray(truth, dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        raise ValueError("forecast_dtw_cost needs non-empty forecast and truth")
    d = dtw_accumulated(np.sqrt(sqeuclidean_cost(a, b)))
    return float(d[-1, -1]) / len(backtrack(d))
