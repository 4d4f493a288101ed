"""`ForecastPredictor`: a joint forecaster as a streaming intent predictor, its torch-backed
variant `NetForecastPredictor`, and the zero-velocity predictor.

Units: metres, world frame.
"""

from __future__ import annotations

from abc import abstractmethod
from collections import deque
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Protocol, cast, get_args

import numpy as np
import torch
from torch import nn

from baselines.base import Belief, Frame, Predictor, PredictorConfig, normalize_log
from baselines.forecast_baselines.motion import (
    HAND_JOINT,
    NECK,
    motion_windows,
    pad_history,
    sequence_motions,
    zero_velocity,
)
from baselines.forecast_baselines.training import (
    joint_mpjpe_loss,
    numpy_to_state,
    state_to_numpy,
    train_forecaster,
)
from baselines.registry import register
from human_models import N_JOINTS, ReachDataset

IntentRule = Literal["end", "closest"]
INTENT_RULES: tuple[str, ...] = get_args(IntentRule)


@dataclass(frozen=True)
class ForecastConfig(PredictorConfig):
    """Options every forecaster shares.

    Attributes:
        history: H, frames of observed motion fed to the forecaster (FST-Trans Sec. 4.3: 25
            frames ≈ 0.83 s at 30 Hz).
        horizon: F, frames forecast. FST-Trans uses 100 (3.3 s); the CPU default 30 (1 s, about
            one assembly reach) keeps training and the no-DCT ablation cheap.
        sigma_m: σ of the target probabilities, metres: ``p_k ∝ exp(-d_k² / (2σ²))`` with d_k
            the distance of target k to the forecast hand path. 0.1 m ≈ a third of the spacing
            of the assembly targets (25–40 cm), so a forecast off by 10 cm stays uncertain.
        intent: ``"end"``: d_k from the last forecast frame; ``"closest"``: the closest
            approach over the forecast path.
        forecast_every: run the forecaster on every n-th update only (reuse the last forecast
            in between); 1 = every update.
        window_stride: stride of the training windows over the continuous motion, frames.
    """

    history: int = 25  # FST-Trans Sec. 4.3
    horizon: int = 30  # FST-Trans: 100; shorter on the CPU
    sigma_m: float = 0.1
    intent: IntentRule = "end"
    forecast_every: int = 1
    window_stride: int = 4

    def __post_init__(self) -> None:
        if self.history < 1 or self.horizon < 1:
            raise ValueError(
                f"history and horizon must be >= 1, got {self.history}, {self.horizon}"
            )
        if not self.sigma_m > 0:
            raise ValueError(f"sigma_m must be > 0 metres, got {self.sigma_m}")
        if self.intent not in INTENT_RULES:
            raise ValueError(f"intent must be one of {INTENT_RULES}, got {self.intent!r}")
        if self.forecast_every < 1:
            raise ValueError(f"forecast_every must be >= 1, got {self.forecast_every}")
        if self.window_stride < 1:
            raise ValueError(f"window_stride must be >= 1, got {self.window_stride}")


def intent_probs(
    hand_path: np.ndarray,
    targets: np.ndarray,
    sigma_m: float,
    rule: IntentRule = "end",
    prior: np.ndarray | None = None,
) -> np.ndarray:
    """(K,) target probabilities from a forecast hand path (F, 3), metres, world frame.

    ``p_k ∝ prior_k · exp(-d_k² / (2σ²))``; d_k is the distance of target k to the last point
    of the path (``rule="end"``) or to its closest point (``"closest"``).
    """
    d = np.linalg.norm(hand_path[:, None, :] - targets[None, :, :], axis=-1)  # (F, K)
    dk = d[-1] if rule == "end" else d.min(axis=0)
    logp = -(dk**2) / (2.0 * sigma_m**2)
    if prior is not None:
        with np.errstate(divide="ignore"):
            logp = logp + np.log(prior)
    return normalize_log(logp)


class ForecastPredictor(Predictor):
    """A forecaster as an intent predictor.

    `update` keeps the last H frames of joints (before H frames exist, the history is padded at
    its front with the first frame), forecasts the next F frames, and returns
    ``Belief.forecast`` (F, 13, 3) in metres, world frame, and ``Belief.probs`` from the forecast
    path of the reaching hand (``hand_r`` or ``hand_l`` by `Layout.hand_side`; `intent_probs`),
    times the task-level prior when `reset` got one. A frame whose joints are NaN repeats the
    previous frame's values for those joints; until a frame with joints arrives the belief is
    uniform (or the prior) with ``forecast=None``.

    Subclasses implement `_fit_windows` (training on local-coordinate windows) and
    `_forecast_local` (padded local history (H+F, 13, 3) -> future frames (F, 13, 3), local).
    """

    config_cls: ClassVar[type[PredictorConfig]] = ForecastConfig
    config: ForecastConfig

    def __init__(self, config: PredictorConfig | None = None, **kwargs: Any) -> None:
        super().__init__(config, **kwargs)
        self._hist: deque[np.ndarray] = deque(maxlen=self.config.history)
        self._n_updates = 0
        self._last_forecast: np.ndarray | None = None
        self._last_joints: np.ndarray | None = None

    # -- fitting -------------------------------------------------------------------------------
    def _fit(self, dataset: ReachDataset) -> None:
        """Train on the continuous motions of `dataset` (`sequence_motions`, `motion_windows`).

        Raises:
            ValueError: when the dataset lacks joints or is empty.
        """
        if len(dataset) == 0:
            raise ValueError("cannot fit on an empty dataset")
        motions = sequence_motions(dataset)
        cfg = self.config
        windows = motion_windows(motions, cfg.history, cfg.horizon, cfg.window_stride)
        self._fit_windows(windows)

    @abstractmethod
    def _fit_windows(self, windows: np.ndarray) -> None:
        """Learn from (N, H+F, 13, 3) local-coordinate windows."""

    @abstractmethod
    def _forecast_local(self, padded: np.ndarray) -> np.ndarray:
        """(F, 13, 3) future frames from the padded local history (H+F, 13, 3)."""

    # -- forecasting ---------------------------------------------------------------------------
    def forecast(self, history: np.ndarray) -> np.ndarray:
        """(F, 13, 3) future joints, metres, world frame, from observed joints (n, 13, 3).

        The last H frames are used; a shorter history is padded at its front with its first
        frame. NaN values must have been filled (see `fill_missing`).
        """
        if not self.is_fitted:
            raise RuntimeError(f"{self.who}: call fit(dataset) or load(path) first")
        h = np.asarray(history, dtype=np.float64)
        if h.ndim != 3 or h.shape[1:] != (N_JOINTS, 3) or len(h) == 0:
            raise ValueError(f"history must be (n>=1, {N_JOINTS}, 3) metres, got {h.shape}")
        H, F = self.config.history, self.config.horizon
        h = h[-H:]
        if len(h) < H:
            h = np.concatenate([np.repeat(h[:1], H - len(h), axis=0), h], axis=0)
        if not np.all(np.isfinite(h)):
            raise ValueError("history has NaN or inf values; fill them first (fill_missing)")
        origin = h[-1, NECK].copy()
        out = self._forecast_local(pad_history(h - origin, F))
        return out + origin

    # -- streaming -----------------------------------------------------------------------------
    def _reset(self) -> None:
        self._hist = deque(maxlen=self.config.history)
        self._n_updates = 0
        self._last_forecast = None
        self._last_joints = None

    def _update(self, frame: Frame) -> Belief:
        if frame.joints is None:
            raise ValueError(
                f"{self.name} forecasts the 13-joint skeleton: Frame.joints must be given "
                "(use a sensor that tracks the body, or a hand-only predictor)"
            )
        j = np.array(frame.joints, dtype=np.float64, copy=True)
        if j.shape != (N_JOINTS, 3):
            raise ValueError(f"Frame.joints must be ({N_JOINTS}, 3) metres, got {j.shape}")
        usable = True
        bad = ~np.isfinite(j)
        if bad.any():
            if self._last_joints is None:
                usable = False  # nothing seen yet
            else:
                j[bad] = self._last_joints[bad]
                usable = bool(np.all(np.isfinite(j)))
        if not usable:
            probs = self._prior if self._prior is not None else np.full(self.n_targets, 1.0)
            return Belief(probs=probs / probs.sum(), forecast=self._last_forecast)
        self._last_joints = j
        self._hist.append(j)
        if self._last_forecast is None or self._n_updates % self.config.forecast_every == 0:
            self._last_forecast = self.forecast(np.stack(self._hist))
        self._n_updates += 1
        layout = self.current_layout
        hand = self._last_forecast[:, HAND_JOINT[layout.hand_side]]
        probs = intent_probs(
            hand, layout.targets, self.config.sigma_m, self.config.intent, self._prior
        )
        return Belief(probs=probs, forecast=self._last_forecast.copy())


# ------------------------------------------------------------------------------------------------
# zero velocity as a predictor
# ------------------------------------------------------------------------------------------------
@register
class ZeroVelocityPredictor(ForecastPredictor):
    """The zero-velocity forecaster (last pose held) as a predictor: its probabilities come from
    the current hand position. Nothing to learn; `fit` only checks the data has joints."""

    name: ClassVar[str] = "zero_velocity"
    config_cls: ClassVar[type[PredictorConfig]] = ForecastConfig

    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {"tiny": {"history": 5, "horizon": 8}}

    def _fit_windows(self, windows: np.ndarray) -> None:
        pass

    def _forecast_local(self, padded: np.ndarray) -> np.ndarray:
        return zero_velocity(padded[: self.config.history], self.config.horizon)


class NetTrainingOptions(Protocol):
    """The training options a `NetForecastPredictor`'s config adds to `ForecastConfig` (each
    network's config declares them with its own defaults: `LtdGcnConfig`, `FstTransConfig`)."""

    seed: int
    epochs: int
    batch_size: int
    lr: float
    lr_gamma: float
    lr_decay_every: int
    progress: bool


class NetForecastPredictor(ForecastPredictor):
    """A `ForecastPredictor` backed by a torch network trained with `train_forecaster`
    (LTD-GCN here, FST-Trans in `baselines.fst_trans`). Subclasses build the network
    (`_new_net`) and may change the training loss (`_loss_fn`)."""

    def __init__(self, config: PredictorConfig | None = None, **kwargs: Any) -> None:
        super().__init__(config, **kwargs)
        self.train_loss: list[float] = []
        self.net = self._build()

    @property
    def training_options(self) -> NetTrainingOptions:
        """`config`, read for its training options."""
        return cast(NetTrainingOptions, self.config)

    @abstractmethod
    def _new_net(self) -> nn.Module:
        """A freshly initialised network for this config."""

    def _loss_fn(self) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        return joint_mpjpe_loss

    def _build(self) -> nn.Module:
        with torch.random.fork_rng():
            torch.manual_seed(self.training_options.seed)
            net = self._new_net()
        net.eval()
        return net

    def _fit_windows(self, windows: np.ndarray) -> None:
        c = self.training_options
        with torch.random.fork_rng():
            torch.manual_seed(c.seed)
            self.net = self._new_net()
            self.train_loss = train_forecaster(
                self.net,
                windows,
                history=self.config.history,
                epochs=c.epochs,
                batch_size=c.batch_size,
                lr=c.lr,
                lr_gamma=c.lr_gamma,
                lr_decay_every=c.lr_decay_every,
                seed=c.seed,
                loss_fn=self._loss_fn(),
                progress=c.progress,
                desc=self.name,
            )

    @torch.no_grad()
    def _forecast_local(self, padded: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(padded[None], dtype=torch.float32)
        out = self.net(x)[0, self.config.history :]
        return out.numpy().astype(np.float64)

    def get_state(self) -> dict[str, Any]:
        return {"weights": state_to_numpy(self.net), "train_loss": list(self.train_loss)}

    def set_state(self, state: dict[str, Any]) -> None:
        self.net = self._build()
        numpy_to_state(self.net, state["weights"])
        self.net.eval()
        self.train_loss = [float(v) for v in state.get("train_loss", [])]
