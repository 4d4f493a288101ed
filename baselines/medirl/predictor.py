"""`MedirlPredictor`: MEDIRL target prediction with re-tracking (Mitra et al., Algorithm 1 and
Eqs. 9–10; the model is described in `baselines.medirl`).

Units: metres, seconds; world frame z-up.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from scipy.ndimage import gaussian_filter1d

from baselines.base import Belief, Frame, Predictor, PredictorConfig, normalize_log
from baselines.features import fill_gaps
from baselines.medirl.config import MedirlConfig
from baselines.medirl.feature_maps import N_FEATURES, feature_maps, normalize_features
from baselines.medirl.mdp import (
    Grid,
    axes_matrix,
    goal_cells,
    layout_forward_axis,
    reach_grid,
    soft_policy,
    soft_value_iteration,
    to_grid_xy,
    to_world_xy,
)
from baselines.medirl.reward import demonstrations, reward_forward, train_reward
from baselines.registry import register
from baselines.retracking import KinematicsWindow, Retracker, offline_clean, train_lstm
from human_models import Layout, ReachDataset


def make_retracker(cfg: MedirlConfig, lstm_w: dict[str, np.ndarray], *, enabled: bool) -> Retracker:
    """A re-tracking module with the LSTM weights `lstm_w` and `cfg`'s fusion options."""
    return Retracker(
        lstm_w,
        blend=cfg.blend,
        spike_threshold_m=cfg.spike_threshold_m,
        max_rejections=cfg.max_rejections,
        enabled=enabled,
        base_window=cfg.retrack_base_window,
    )


def grid_axes(cfg: MedirlConfig, layout: Layout) -> np.ndarray:
    """(2, 2) world-to-grid matrix of `cfg.forward` on `layout` (`MedirlConfig.forward`)."""
    return axes_matrix(layout_forward_axis(layout) if cfg.forward == "layout" else cfg.forward)


def make_grid(
    cfg: MedirlConfig, layout: Layout, paths: list[np.ndarray], axes: np.ndarray | None = None
) -> Grid:
    """The grid (see `MedirlConfig.grid_region`) in the grid frame of `axes` (None: the world
    frame); `paths` are the training hand paths in that frame (each (T, >=2), metres, finite
    rows)."""
    axes = np.eye(2) if axes is None else axes
    if cfg.grid_low_xy is not None and cfg.grid_high_xy is not None:
        return Grid(cfg.grid_low_xy, cfg.grid_high_xy, cfg.grid_size)
    if cfg.grid_region == "workspace":
        lo_w, hi_w = layout.workspace_low[:2], layout.workspace_high[:2]
        corners = to_grid_xy(np.array([lo_w, hi_w, [lo_w[0], hi_w[1]], [hi_w[0], lo_w[1]]]), axes)
        lo, hi = corners.min(axis=0), corners.max(axis=0)
        return Grid((float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1])), cfg.grid_size)
    return reach_grid(paths, layout, cfg.grid_size, cfg.grid_margin_m, axes)


def expert_paths(
    cfg: MedirlConfig, hands: list[np.ndarray]
) -> tuple[list[np.ndarray], dict[str, np.ndarray], list[float]]:
    """The expert data of training hand paths (each (T, 3), metres): the re-tracking LSTM learns
    one-step prediction from smoothed copies, then re-tracks every path (paper Sec. III, Fig. 1
    and Sec. V). Returns the re-tracked (x, y) paths, the LSTM weights and its loss history."""
    refs = [offline_clean(h) for h in hands]
    lstm_w, lstm_loss = train_lstm(refs, **cfg.lstm_options())
    rt = make_retracker(cfg, lstm_w, enabled=True)
    expert = [fill_gaps(rt.run(h), min_valid=1)[:, :2] for h in hands]
    if cfg.expert_smoothing_frames > 0:  # offline, training only (not in the paper)
        expert = [
            gaussian_filter1d(p, cfg.expert_smoothing_frames, axis=0, mode="nearest")
            for p in expert
        ]
    return expert, lstm_w, lstm_loss


def policy_tables(
    r: np.ndarray, succ: np.ndarray, goal: np.ndarray, horizon: int, unreachable_penalty: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per goal, soft values (K, S) floored `unreachable_penalty` nats below the lowest finite
    one, and the most likely next cell (K, S) under the soft policy (-1 in goal cells)."""
    values = soft_value_iteration(r, succ, goal, horizon)
    finite = np.isfinite(values)
    floor = float(values[finite].min()) - unreachable_penalty
    values = np.where(finite, values, floor)
    pi = soft_policy(r, values, succ)
    best_next = np.where(
        goal,
        -1,
        np.take_along_axis(np.broadcast_to(succ, pi.shape), pi.argmax(-1)[..., None], axis=-1)[
            ..., 0
        ],
    )
    return values, best_next.astype(np.int64)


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
    legacy_defaults: ClassVar[Mapping[str, Any]] = {"goal_exit": "keep"}
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        # a very small, fast model (contract tests, the quick suite)
        "tiny": {
            "grid_size": 8,
            "hidden": (16, 16),
            "irl_iterations": 5,
            "lstm_hidden": 8,
            "lstm_encoder": 8,
            "lstm_epochs": 3,
            "kin_window": 4,
            "progress": False,
        },
    }
    config: MedirlConfig

    def __init__(self, config: MedirlConfig | None = None, **kwargs: Any) -> None:
        super().__init__(config, **kwargs)
        self._fitted: dict[str, Any] | None = None
        self.history: dict[str, list[float]] = {}
        #: streaming state: first and current cell, goals arrived at (see `_reset_stream`)
        self._c0: int | None = None
        self._c: int | None = None
        self._arrived = np.zeros(0, dtype=bool)

    def _fit(self, dataset: ReachDataset) -> None:
        """Train on `dataset` (hand paths, targets)."""
        cfg = self.config
        layout = dataset.layout
        trajs = [tr for tr in dataset if int(np.all(np.isfinite(tr.hand), axis=1).sum()) >= 3]
        if not trajs:
            raise ValueError("MEDIRL needs training reaches with at least 3 finite hand frames")
        rate = float(np.median([tr.rate_hz for tr in trajs]))
        k = layout.n_targets
        axes = grid_axes(cfg, layout)
        goals_xy = to_grid_xy(layout.targets, axes)
        expert, lstm_w, lstm_loss = expert_paths(cfg, [tr.hand for tr in trajs])
        expert = [to_grid_xy(p, axes) for p in expert]
        grid = make_grid(cfg, layout, expert, axes)
        maps = feature_maps(
            expert,
            grid,
            goals_xy,
            kin_window=cfg.kin_window,
            dt=1.0 / rate,
            bandwidth_m=cfg.kernel_bandwidth_m,
            detour_scale_m=cfg.detour_scale_m,
        )
        radius = (
            np.asarray(layout.target_radius_m, dtype=np.float64)
            if cfg.goal_radius_m is None
            else np.full(k, cfg.goal_radius_m)
        )
        goal = goal_cells(grid, goals_xy, maps.dist_goal, radius)
        succ = grid.successors()
        labels = np.array([tr.target for tr in trajs])
        demos = demonstrations(expert, labels, grid, goal, succ, forward=cfg.forward_projection)
        weights, r, hist = train_reward(
            maps.features,
            succ,
            goal,
            demos,
            hidden=cfg.hidden,
            iterations=cfg.irl_iterations,
            lr=cfg.lr,
            weight_decay=cfg.weight_decay,
            horizon=cfg.n_sweeps,
            seed=cfg.seed,
            progress=cfg.progress,
        )
        values, best_next = policy_tables(r, succ, goal, cfg.n_sweeps, cfg.unreachable_penalty)
        self._fitted = {
            "grid_low": np.asarray(grid.low_xy, dtype=np.float64),
            "grid_high": np.asarray(grid.high_xy, dtype=np.float64),
            "axes": axes,
            "rate_hz": rate,
            "goals": np.asarray(layout.targets, dtype=np.float64),
            "start_xy": maps.start_xy,
            "vdes": maps.vdes,
            "feat_lo": maps.lo,
            "feat_hi": maps.hi,
            "features": maps.features,
            "dist_goal": maps.dist_goal,
            "goal": goal,
            "reward": r,
            "values": values,
            "best_next": best_next,
            "reward_net": weights,
            "lstm": lstm_w,
        }
        self.history = {**hist, "lstm_loss": lstm_loss}
        self._prepare()

    # -- streaming ---------------------------------------------------------------------------
    @property
    def fitted_state(self) -> dict[str, Any]:
        """The fitted state (what `get_state` saves, without the history): grid bounds (m, grid
        frame), the world-to-grid matrix ``axes`` (2, 2), features, goal cells, rewards, soft
        values, most likely next cells, the reward net's and the re-tracking LSTM's weights."""
        if self._fitted is None:
            raise RuntimeError(f"{self.who}: call fit(dataset) or load(path) first")
        return self._fitted

    @property
    def grid(self) -> Grid:
        """The fitted grid of the MDP (grid frame: `to_grid` maps world points into it)."""
        f = self.fitted_state
        return Grid(
            (float(f["grid_low"][0]), float(f["grid_low"][1])),
            (float(f["grid_high"][0]), float(f["grid_high"][1])),
            self.config.grid_size,
        )

    def to_grid(self, xy: np.ndarray) -> np.ndarray:
        """(..., 2) grid-frame (x, y) of world points (..., >=2), metres."""
        return to_grid_xy(xy, self._axes)

    @property
    def cell(self) -> int | None:
        """The path's current state (cell), None before the hand has entered the grid."""
        return self._c

    @property
    def arrived(self) -> np.ndarray:
        """(K,) goals whose absorbing goal cells the path has entered (a copy)."""
        return self._arrived.copy()

    def retracker(self) -> Retracker:
        """A fresh re-tracking module with the fitted LSTM and this config's fusion options
        (enabled whatever `retracking` says), e.g. to re-track whole paths offline."""
        return make_retracker(self.config, self.fitted_state["lstm"], enabled=True)

    def _prepare(self) -> None:
        """Derived streaming objects from the fitted state."""
        f = self.fitted_state
        self._grid_obj = self.grid
        self._axes = np.asarray(f.get("axes", np.eye(2)), dtype=np.float64)
        self._centers = to_world_xy(self._grid_obj.centers(), self._axes)
        self._retracker = make_retracker(self.config, f["lstm"], enabled=self.config.retracking)
        self._kin = KinematicsWindow(self.config.kin_window, 1.0 / float(f["rate_hz"]))
        self._reset_stream()

    def _reset_stream(self) -> None:
        self._c0 = None
        self._c = None
        k = self.fitted_state["values"].shape[0]
        self._sum_r = np.zeros(k)
        #: the same sum with no goal absorbing (every cell entered, every frame's correction)
        self._sum_all = np.zeros(k)
        #: goals whose absorbing goal cells the path has entered (their Eq. 9 sum is complete)
        self._arrived = np.zeros(k, dtype=bool)
        self._last_p: np.ndarray | None = None
        self._kin_now: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def _reset(self) -> None:
        self._retracker.reset()
        self._kin.reset()
        self._reset_stream()
        with np.errstate(divide="ignore"):
            self._log_prior = (
                np.zeros(self.n_targets) if self._prior is None else np.log(self._prior)
            )

    def observed_reward(self, cell: int, speed_mps: float, acc2: float, jerk2: float) -> np.ndarray:
        """(K,) reward of `cell` for each goal with the hand's own speed (m/s), squared
        acceleration (m²/s⁴) and squared jerk (m²/s⁶) in the features."""
        f = self.fitted_state
        k = f["values"].shape[0]
        raw = np.zeros((k, N_FEATURES))  # column 0 is taken from the (normalised) map below
        raw[:, 1] = -((np.polyval(f["vdes"], f["dist_goal"][:, cell]) - speed_mps) ** 2)
        raw[:, 2] = acc2
        raw[:, 3] = jerk2
        feats = normalize_features(raw, f["feat_lo"], f["feat_hi"])
        feats[:, 0] = f["features"][:, cell, 0]
        return reward_forward(f["reward_net"], feats)

    def _update(self, frame: Frame) -> Belief:
        """Re-track the frame, move to its cell, add the step's reward (Eq. 9), Bayes (Eq. 10)."""
        f = self.fitted_state
        hand = np.asarray(frame.hand, dtype=np.float64)
        if self.config.retracking:
            p = self._retracker.step(hand)
        else:
            p = hand if bool(np.all(np.isfinite(hand))) else None  # dropout: skip the frame
        if p is None:
            return self._belief()
        self._last_p = p
        self._kin_now = self._kin.push(p[:2])
        q = to_grid_xy(p, self._axes)
        if self._c0 is None and not self._grid_obj.contains(q):
            return self._belief()  # not yet in the workspace: no MDP state, the prior holds
        c = self._grid_obj.cell_of(q)
        if self.config.forward_projection:
            c = self._grid_obj.forward_cell(c, self._c)
        if self._c0 is None:
            self._c0 = self._c = c
            if self.config.stop_at_goal:
                self._arrived |= f["goal"][:, c]
            return self._belief()
        active = ~self._arrived
        prev = self._c
        assert prev is not None  # set with _c0, at the first cell
        if c != prev:  # Eq. 9: the reward of every state entered (cells crossed too)
            for m in self._grid_obj.line(prev, c):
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
        f = self.fitted_state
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
        f = self.fitted_state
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
        f = self.fitted_state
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
