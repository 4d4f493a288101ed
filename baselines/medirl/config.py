"""The options of `MedirlPredictor` (Mitra et al.; paper values noted where the default differs).

Measured effects of the options are in ``docs/results_medirl.md``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, get_args

from baselines.base import PredictorConfig

OnlineFeatures = Literal["observed", "map"]
ONLINE_FEATURES: tuple[str, ...] = get_args(OnlineFeatures)
GoalExit = Literal["rescore", "keep"]
GOAL_EXITS: tuple[str, ...] = get_args(GoalExit)
GridRegion = Literal["reaches", "workspace"]
GRID_REGIONS: tuple[str, ...] = get_args(GridRegion)
Forward = Literal["layout", "+x", "-x", "+y", "-y"]
FORWARDS: tuple[str, ...] = get_args(Forward)


@dataclass(frozen=True)
class MedirlConfig(PredictorConfig):
    """MEDIRL options. Paper values (Mitra et al.) are noted where the CPU default differs.

    Attributes:
        grid_size: cells per side (paper Sec. III-A: 30 × 30 over the 60 × 60 cm workspace).
            Over the larger ``"reaches"`` region of `handover` (≈ 78 cm) 30 cells are 2.6 cm;
            39 gives the paper's 2 cm cells.
        grid_region: where the grid lies when `grid_low_xy` / `grid_high_xy` are not given.
            ``"reaches"`` (default): the smallest square, centred on the bounding box of the
            training reaches (re-tracked, every frame) and the target discs plus a margin of
            `grid_margin_m`, so that a reach is in the MDP from its first frame. ``"workspace"``:
            the layout's workspace x, y (the paper's 60 × 60 cm; on `handover` the hand starts
            at x = 0.28 m, outside it, and the first ~20 % of every reach would have no state).
            Labels are not used for the region; it is fixed at `fit` and saved.
        grid_margin_m: margin of the ``"reaches"`` region around the data (metres).
        grid_low_xy, grid_high_xy: explicit grid bounds in metres, grid frame (override
            `grid_region`).
        forward: the world axis the MDP's forward actions follow (paper: away from the person).
            ``"layout"`` (default): the axis nearest the direction from the layout's person
            (``human_bases``) to its targets (`baselines.medirl.mdp.layout_forward_axis`; +x on
            every built-in layout, any axis on a layout fitted to recorded data in its own
            frame); or one of ``"+x"``, ``"-x"``, ``"+y"``, ``"-y"``. Fixed at `fit` and saved.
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
            keeps the likelihood frozen at the entry.
        retracking: run the re-tracking module on streamed frames (off: measurements pass
            through, dropout frames are skipped). Fitting always re-tracks the training reaches
            (paper Sec. V: the reward is learned from re-tracked motion in all cases).
        lstm_hidden, lstm_layers: re-tracking LSTM (paper Sec. III-C: 3 layers of 500).
        lstm_encoder: width of its linear encoder (paper: not stated).
        lstm_epochs, lstm_lr, lstm_noise_m: its full-batch training (noise added to inputs).
        retrack_base_window: positions of the linear extrapolation the LSTM predicts a residual
            against (2 = constant velocity).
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
    forward: Forward = "layout"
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
        if self.forward not in FORWARDS:
            raise ValueError(f"forward must be one of {FORWARDS}, got {self.forward!r}")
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

    def lstm_options(self) -> dict[str, Any]:
        """The keyword options of `baselines.retracking.train_lstm` (the ``lstm_*`` options, the
        seed, the progress bar and `retrack_base_window`)."""
        names = ("hidden", "layers", "encoder", "epochs", "lr", "noise_m")
        opts: dict[str, Any] = {name: getattr(self, f"lstm_{name}") for name in names}
        return {
            **opts,
            "seed": self.seed,
            "progress": self.progress,
            "base_window": self.retrack_base_window,
        }

    @property
    def n_sweeps(self) -> int:
        """Soft value iteration sweeps and propagation steps (`horizon`; None: 2 · grid_size)."""
        return self.horizon if self.horizon is not None else 2 * self.grid_size
