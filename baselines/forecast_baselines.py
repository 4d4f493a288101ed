"""Joint-motion forecasting: the shared machinery and the comparators of FST-Trans.

What lives here (FST-Trans itself is `baselines.fst_trans`):

- the orthonormal DCT-II basis (`dct_matrix`) and the padding of a history with its last frame
  (Mao et al. 2019, "Learning Trajectory Dependencies for Human Motion Prediction" (LTD), Sec. 3.1;
  FST-Trans Eqs. 1–2);
- training windows cut from the *continuous* motion of task sequences (`sequence_motions`,
  `motion_windows`), in body-centred coordinates;
- the metrics MPJPE and FDE (FST-Trans Sec. 4.2);
- `ForecastPredictor`, the streaming predictor all forecasters share: it keeps the last H frames,
  forecasts F future frames on every update and turns the forecast hand path into target
  probabilities;
- the comparators: `zero_velocity` (the last pose held) and `LtdGcn`, a DCT + graph-convolution
  network with a learnable adjacency in the style of LTD, registered as ``"zero_velocity"`` and
  ``"ltd_gcn"``.

Coordinates: a forecaster sees a window in *local* coordinates, metres, world axes, origin at the
neck of the last history frame (``joints[H-1, 0]``); world positions are that plus the origin. The
subjects of every layout face the same way, so a translation (no rotation) is enough.
"""

from __future__ import annotations

import math
from abc import abstractmethod
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch
from torch import nn

from baselines.base import Belief, Frame, Predictor, PredictorConfig, normalize_log, register
from human_models import N_JOINTS, Layout, ReachDataset

IntentRule = Literal["end", "closest"]
INTENT_RULES: tuple[str, ...] = ("end", "closest")

#: index of the neck in `human_models.JOINT_NAMES`: the origin of local coordinates
NECK = 0
#: indices of hand_l / hand_r in `human_models.JOINT_NAMES`
HAND_JOINT = {"left": 9, "right": 10}


# ------------------------------------------------------------------------------------------------
# DCT, padding, windows
# ------------------------------------------------------------------------------------------------
def dct_matrix(n: int) -> np.ndarray:
    """(n, n) orthonormal DCT-II basis D (rows = basis trajectories), float64.

    ``D[k, i] = c_k cos(π (2i + 1) k / (2n))`` with ``c_0 = sqrt(1/n)``, ``c_k = sqrt(2/n)``;
    ``D @ x`` equals ``scipy.fft.dct(x, type=2, norm="ortho", axis=0)`` and ``D.T @ D = I``
    (FST-Trans Eqs. 1–2: Y = D X, X = Dᵀ Y).
    """
    if n < 1:
        raise ValueError(f"DCT size must be >= 1, got {n}")
    k = np.arange(n)[:, None]
    i = np.arange(n)[None, :]
    d = np.sqrt(2.0 / n) * np.cos(np.pi * (2 * i + 1) * k / (2 * n))
    d[0] /= np.sqrt(2.0)
    return d


def pad_history(history: np.ndarray, horizon: int) -> np.ndarray:
    """(H + F, ...) the history (H, ...) followed by F copies of its last frame (FST-Trans
    Sec. 3.3: X̃ = (x_1, …, x_H, …, x_H))."""
    history = np.asarray(history)
    tail = np.repeat(history[-1:], horizon, axis=0)
    return np.concatenate([history, tail], axis=0)


def fill_missing(joints: np.ndarray) -> np.ndarray:
    """(T, J, 3) copy with NaN entries replaced by the joint's previous valid value (leading
    NaNs by the first valid one); all-NaN joints stay NaN."""
    out = np.array(joints, dtype=np.float64, copy=True)
    bad = ~np.isfinite(out)
    if not bad.any():
        return out
    t_idx = np.arange(out.shape[0])
    for j in range(out.shape[1]):
        for c in range(out.shape[2]):
            col = out[:, j, c]
            ok = ~bad[:, j, c]
            if not ok.any() or ok.all():
                continue
            last = np.maximum.accumulate(np.where(ok, t_idx, -1))
            first = int(np.flatnonzero(ok)[0])
            last[last < 0] = first
            out[:, j, c] = col[last]
    return out


def sequence_motions(dataset: ReachDataset) -> list[np.ndarray]:
    """The continuous joint motions of a dataset, each (T, 13, 3) in metres, world frame.

    Reaches sharing ``meta["sequence"]`` (and subject) are concatenated in ``meta["step"]``
    order (DESIGN.md, task sequences); a reach without ``meta["sequence"]`` is a motion of its
    own. Where a reach starts exactly where the previous one ended (the same instant, hand
    within 1 mm), its first frame is dropped so the seam is not a standstill frame. Missing
    values are filled forward (`fill_missing`). Order: by (subject, sequence), then reaches
    without a sequence in dataset order — deterministic.

    Raises:
        ValueError: when a reach has no joints (forecasters need the 13-joint skeleton).
    """
    groups: dict[tuple[str, str], list[tuple[int, Any]]] = {}
    singles: list[np.ndarray] = []
    for i, tr in enumerate(dataset):
        if tr.joints is None:
            raise ValueError(
                f"reach {i} of the dataset has no joints; joint forecasters need the 13-joint "
                "skeleton (ReachTrajectory.joints): synthesize the data or use a sensor that "
                "tracks the body"
            )
        if "sequence" in tr.meta:
            key = (tr.subject, str(tr.meta["sequence"]))
            groups.setdefault(key, []).append((int(tr.meta.get("step", i)), tr))
        else:
            singles.append(fill_missing(tr.joints))
    motions = []
    for key in sorted(groups):
        parts: list[np.ndarray] = []
        prev_hand: np.ndarray | None = None
        for _, tr in sorted(groups[key], key=lambda st: st[0]):
            j = tr.joints
            if (
                prev_hand is not None
                and np.all(np.isfinite(tr.hand[0]))
                and float(np.linalg.norm(tr.hand[0] - prev_hand)) < 1e-3
                and len(tr) > 1
            ):
                j = j[1:]
            parts.append(j)
            prev_hand = tr.hand[-1]
        motions.append(fill_missing(np.concatenate(parts, axis=0)))
    return motions + singles


def motion_windows(
    motions: Sequence[np.ndarray], history: int, horizon: int, stride: int = 1
) -> np.ndarray:
    """(N, H + F, 13, 3) sliding windows in local coordinates (origin: the neck of frame H-1).

    A motion shorter than H + F gives one window, padded at the end with its last frame (the
    person at rest). Windows with NaN left (a joint never seen) are skipped.
    """
    if history < 1 or horizon < 1 or stride < 1:
        raise ValueError("history, horizon and stride must be >= 1")
    n = history + horizon
    out = []
    for m in motions:
        if len(m) < n:
            m = pad_history(m, n - len(m))
        for s in range(0, len(m) - n + 1, stride):
            w = m[s : s + n] - m[s + history - 1, NECK]
            if np.all(np.isfinite(w)):
                out.append(w)
    if not out:
        return np.zeros((0, n, N_JOINTS, 3))
    return np.stack(out)


# ------------------------------------------------------------------------------------------------
# metrics
# ------------------------------------------------------------------------------------------------
def mpjpe_per_frame(pred: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """(F,) mean per-joint position error at each future frame, metres.

    ``pred``, ``truth``: (..., F, J, 3); the mean runs over the leading axes and the joints.
    """
    pred, truth = np.asarray(pred), np.asarray(truth)
    if pred.shape != truth.shape:
        raise ValueError(f"pred {pred.shape} and truth {truth.shape} must have the same shape")
    err = np.linalg.norm(pred - truth, axis=-1)  # (..., F, J)
    return err.reshape(-1, err.shape[-2], err.shape[-1]).mean(axis=(0, 2))


def mpjpe(pred: np.ndarray, truth: np.ndarray) -> float:
    """Mean per-joint position error (FST-Trans Sec. 4.2): mean L2 distance over future frames and
    joints, metres. Shapes (..., F, J, 3)."""
    return float(mpjpe_per_frame(pred, truth).mean())


def fde(pred: np.ndarray, truth: np.ndarray) -> float:
    """Final displacement error (FST-Trans Sec. 4.2): mean L2 distance over the joints at the
    last future frame, metres. Shapes (..., F, J, 3)."""
    return float(mpjpe_per_frame(pred, truth)[-1])


# ------------------------------------------------------------------------------------------------
# zero velocity
# ------------------------------------------------------------------------------------------------
def zero_velocity(history: np.ndarray, horizon: int) -> np.ndarray:
    """(F, J, 3) the last pose of ``history`` (H, J, 3) held for ``horizon`` frames."""
    history = np.asarray(history, dtype=np.float64)
    return np.repeat(history[-1:], horizon, axis=0)


# ------------------------------------------------------------------------------------------------
# training loop shared by the torch forecasters
# ------------------------------------------------------------------------------------------------
def joint_mpjpe_loss(pred: torch.Tensor, truth: torch.Tensor) -> torch.Tensor:
    """Mean L2 distance over every frame and joint (LTD's training loss). (B, T, J, 3)."""
    return torch.linalg.vector_norm(pred - truth, dim=-1).mean()


def train_forecaster(
    net: nn.Module,
    windows: np.ndarray,
    *,
    history: int,
    epochs: int,
    batch_size: int,
    lr: float,
    lr_gamma: float,
    lr_decay_every: int,
    seed: int,
    loss_fn: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    progress: bool = True,
    desc: str = "train",
    max_steps: int | None = None,
) -> list[float]:
    """Train ``net`` (padded history (B, H+F, J, 3) -> full sequence (B, H+F, J, 3)) with Adam on
    local-coordinate windows; returns the mean training loss of every epoch (or, with
    ``max_steps``, of every step). Learning rate times ``lr_gamma`` every ``lr_decay_every``
    epochs (a multi-step schedule). Shuffling comes from ``seed``; call inside a seeded
    `torch.random.fork_rng` for deterministic dropout and initialization.
    """
    from tqdm.auto import tqdm

    if len(windows) == 0:
        raise ValueError(
            "no training windows: the dataset's motions are empty or all NaN; check the data"
        )
    if len(windows) == 1:  # batch norm needs two samples per batch
        windows = np.concatenate([windows, windows])
    truth_all = torch.as_tensor(windows, dtype=torch.float32)
    hist = truth_all[:, :history]
    inp_all = torch.cat([hist, hist[:, -1:].expand(-1, windows.shape[1] - history, -1, -1)], 1)
    if hasattr(net, "set_standardization"):  # data statistics, before the first step
        net.set_standardization(inp_all, truth_all)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    milestones = list(range(lr_decay_every, max(epochs, 1), lr_decay_every))
    sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=milestones, gamma=lr_gamma)
    rng = np.random.default_rng(seed)
    losses: list[float] = []
    net.train()
    steps = 0
    bar = tqdm(range(epochs), desc=desc, disable=not progress, leave=False)
    for _ in bar:
        order = rng.permutation(len(windows))
        total, count = 0.0, 0
        for s in range(0, len(order), batch_size):
            idx = torch.as_tensor(order[s : s + batch_size])
            if len(idx) == 1 and batch_size > 1:
                continue  # a batch of one breaks batch norm (LTD) in training mode
            opt.zero_grad()
            loss = loss_fn(net(inp_all[idx]), truth_all[idx])
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
            count += len(idx)
            steps += 1
            if max_steps is not None:
                losses.append(float(loss.detach()))
                if steps >= max_steps:
                    break
        sched.step()
        if max_steps is None:
            losses.append(total / count)
        bar.set_postfix(loss=f"{total / count:.4f}")
        if max_steps is not None and steps >= max_steps:
            break
    net.eval()
    return losses


def state_to_numpy(net: nn.Module) -> dict[str, np.ndarray]:
    """The module's state dict as numpy arrays (exact copies, for checkpoints)."""
    return {k: v.detach().cpu().numpy().copy() for k, v in net.state_dict().items()}


def numpy_to_state(net: nn.Module, weights: dict[str, Any]) -> None:
    """Load `state_to_numpy` output into ``net`` (strict: every key must match)."""
    sd = {k: torch.from_numpy(np.asarray(v).copy()) for k, v in weights.items()}
    net.load_state_dict(sd, strict=True)


# ------------------------------------------------------------------------------------------------
# the streaming predictor shared by all forecasters
# ------------------------------------------------------------------------------------------------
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
        self._fitted = False
        self._hist: deque[np.ndarray] = deque(maxlen=self.config.history)
        self._n_updates = 0
        self._last_forecast: np.ndarray | None = None
        self._last_joints: np.ndarray | None = None

    # -- fitting -------------------------------------------------------------------------------
    def fit(self, dataset: ReachDataset) -> ForecastPredictor:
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
        self.fitted_layout = dataset.layout
        self._fitted = True
        return self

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
        if not self._fitted:
            raise RuntimeError(f"{type(self).__name__}: call fit(dataset) before forecasting")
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
    def reset(
        self, layout: Layout, *, start: int | None = None, prior: np.ndarray | None = None
    ) -> None:
        super().reset(layout, start=start, prior=prior)
        self._hist = deque(maxlen=self.config.history)
        self._n_updates = 0
        self._last_forecast = None
        self._last_joints = None

    def update(self, frame: Frame) -> Belief:
        layout = self.layout
        if layout is None:
            raise RuntimeError(f"{type(self).__name__}: call reset(layout) before update()")
        if not self._fitted:
            raise RuntimeError(f"{type(self).__name__}: call fit(dataset) before update()")
        if frame.joints is None:
            raise ValueError(
                f"{self.name} forecasts the 13-joint skeleton: Frame.joints must be given "
                "(use a sensor that tracks the body, or a hand-only predictor)"
            )
        j = np.array(frame.joints, dtype=np.float64, copy=True)
        if j.shape != (N_JOINTS, 3):
            raise ValueError(f"Frame.joints must be ({N_JOINTS}, 3) metres, got {j.shape}")
        bad = ~np.isfinite(j)
        if bad.any():
            if self._last_joints is None:
                j = None  # nothing seen yet
            else:
                j[bad] = self._last_joints[bad]
                if not np.all(np.isfinite(j)):
                    j = None
        if j is None:
            probs = self._prior if self._prior is not None else np.full(self.n_targets, 1.0)
            return Belief(probs=probs / probs.sum(), forecast=self._last_forecast)
        self._last_joints = j
        self._hist.append(j)
        if self._last_forecast is None or self._n_updates % self.config.forecast_every == 0:
            self._last_forecast = self.forecast(np.stack(self._hist))
        self._n_updates += 1
        hand = self._last_forecast[:, HAND_JOINT[layout.hand_side]]
        probs = intent_probs(hand, layout.targets, self.config.sigma_m, self.config.intent,
                             self._prior)  # fmt: skip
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

    @classmethod
    def tiny_config(cls) -> dict[str, Any]:
        """Small options for fast tests."""
        return {"history": 5, "horizon": 8}

    def _fit_windows(self, windows: np.ndarray) -> None:
        pass

    def _forecast_local(self, padded: np.ndarray) -> np.ndarray:
        return zero_velocity(padded[: self.config.history], self.config.horizon)

    def get_state(self) -> dict[str, Any]:
        return {"fitted": self._fitted}

    def set_state(self, state: dict[str, Any]) -> None:
        self._fitted = bool(state["fitted"])


# ------------------------------------------------------------------------------------------------
# LTD-style DCT + graph convolution
# ------------------------------------------------------------------------------------------------
class GraphConv(nn.Module):
    """Graph convolution with a learnable adjacency (LTD Sec. 3.2): ``H' = A H W + b``.

    Input (B, K, F_in) with K nodes (joint coordinates) -> (B, K, F_out); A (K, K) is learned,
    not the kinematic tree.
    """

    def __init__(self, in_features: int, out_features: int, n_nodes: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(in_features, out_features))
        self.adjacency = nn.Parameter(torch.empty(n_nodes, n_nodes))
        self.bias = nn.Parameter(torch.empty(out_features))
        # uniform(±1/sqrt(F_out)), as in LTD's reference implementation
        bound = 1.0 / math.sqrt(out_features)
        for p in (self.weight, self.adjacency, self.bias):
            nn.init.uniform_(p, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.adjacency @ (x @ self.weight) + self.bias


class GCBlock(nn.Module):
    """LTD's residual block: two graph convolutions, each with batch norm, tanh and dropout,
    plus the identity."""

    def __init__(self, features: int, n_nodes: int, dropout: float) -> None:
        super().__init__()
        self.gc1 = GraphConv(features, features, n_nodes)
        self.bn1 = nn.BatchNorm1d(n_nodes * features)
        self.gc2 = GraphConv(features, features, n_nodes)
        self.bn2 = nn.BatchNorm1d(n_nodes * features)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, k, f = x.shape
        y = self.drop(torch.tanh(self.bn1(self.gc1(x).reshape(b, -1)).reshape(b, k, f)))
        y = self.drop(torch.tanh(self.bn2(self.gc2(y).reshape(b, -1)).reshape(b, k, f)))
        return y + x


class LtdGcn(nn.Module):
    """DCT + GCN forecaster (LTD, Mao et al. 2019).

    The padded sequence (B, T, J, 3) is projected on the first L DCT bases; each joint coordinate
    is a graph node whose feature is its L coefficients; an input graph convolution, residual
    GC blocks and an output graph convolution predict the coefficients of the whole sequence as
    a residual over the input's; the iDCT gives (B, T, J, 3).
    """

    def __init__(
        self, n_frames: int, n_coeffs: int, hidden: int, n_blocks: int, dropout: float
    ) -> None:
        super().__init__()
        if not 1 <= n_coeffs <= n_frames:
            raise ValueError(f"n_coeffs must be in 1..{n_frames}, got {n_coeffs}")
        nodes = N_JOINTS * 3
        d = torch.as_tensor(dct_matrix(n_frames)[:n_coeffs], dtype=torch.float32)
        self.register_buffer("dct", d, persistent=False)
        self.gc_in = GraphConv(n_coeffs, hidden, nodes)
        self.bn_in = nn.BatchNorm1d(nodes * hidden)
        self.blocks = nn.ModuleList(GCBlock(hidden, nodes, dropout) for _ in range(n_blocks))
        self.gc_out = GraphConv(hidden, n_coeffs, nodes)
        self.drop = nn.Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, t, j, c = x.shape
        coeffs = torch.einsum("lt,btk->bkl", self.dct, x.reshape(b, t, j * c))  # (B, nodes, L)
        y = self.gc_in(coeffs)
        y = self.drop(torch.tanh(self.bn_in(y.reshape(b, -1)).reshape(y.shape)))
        for blk in self.blocks:
            y = blk(y)
        out = self.gc_out(y) + coeffs
        return torch.einsum("lt,bkl->btk", self.dct, out).reshape(b, t, j, c)


@dataclass(frozen=True)
class LtdGcnConfig(ForecastConfig):
    """Options of the LTD-style comparator.

    LTD's published sizes: ``hidden=256``, 12 residual GC blocks (``n_blocks=12``), dropout 0.5,
    Adam (lr 5e-4). The CPU defaults are smaller; for a like-for-like comparison the training
    schedule (epochs, batch, lr and its decay) matches `FstTransConfig`'s.
    """

    n_coeffs: int = 20  # L; FST-Trans Sec. 4.3 uses 20 for both models' DCT
    hidden: int = 64  # LTD: 256
    n_blocks: int = 2  # LTD: 12
    dropout: float = 0.2  # LTD: 0.5
    epochs: int = 24
    batch_size: int = 64
    lr: float = 1e-3  # LTD: 5e-4
    lr_gamma: float = 0.9
    lr_decay_every: int = 1
    seed: int = 0
    progress: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if not 1 <= self.n_coeffs <= self.history + self.horizon:
            raise ValueError(
                f"n_coeffs must be in 1..history+horizon={self.history + self.horizon}"
            )
        if self.hidden < 1 or self.n_blocks < 0 or self.epochs < 0 or self.batch_size < 1:
            raise ValueError("hidden, batch_size >= 1 and n_blocks, epochs >= 0 required")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")


class NetForecastPredictor(ForecastPredictor):
    """A `ForecastPredictor` backed by a torch network trained with `train_forecaster`
    (LTD-GCN here, FST-Trans in `baselines.fst_trans`). Subclasses build the network
    (`_new_net`) and may change the training loss (`_loss_fn`)."""

    def __init__(self, config: PredictorConfig | None = None, **kwargs: Any) -> None:
        super().__init__(config, **kwargs)
        self.train_loss: list[float] = []
        self.net = self._build()

    @abstractmethod
    def _new_net(self) -> nn.Module:
        """A freshly initialised network for this config."""

    def _loss_fn(self) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        return joint_mpjpe_loss

    def _build(self) -> nn.Module:
        with torch.random.fork_rng():
            torch.manual_seed(self.config.seed)
            net = self._new_net()
        net.eval()
        return net

    def _fit_windows(self, windows: np.ndarray) -> None:
        c = self.config
        with torch.random.fork_rng():
            torch.manual_seed(c.seed)
            self.net = self._new_net()
            self.train_loss = train_forecaster(
                self.net, windows, history=c.history, epochs=c.epochs, batch_size=c.batch_size,
                lr=c.lr, lr_gamma=c.lr_gamma, lr_decay_every=c.lr_decay_every, seed=c.seed,
                loss_fn=self._loss_fn(), progress=c.progress, desc=self.name,
            )  # fmt: skip

    @torch.no_grad()
    def _forecast_local(self, padded: np.ndarray) -> np.ndarray:
        x = torch.as_tensor(padded[None], dtype=torch.float32)
        out = self.net(x)[0, self.config.history :]
        return out.numpy().astype(np.float64)

    def get_state(self) -> dict[str, Any]:
        return {"fitted": self._fitted, "weights": state_to_numpy(self.net),
                "train_loss": list(self.train_loss)}  # fmt: skip

    def set_state(self, state: dict[str, Any]) -> None:
        self.net = self._build()
        numpy_to_state(self.net, state["weights"])
        self.net.eval()
        self.train_loss = [float(v) for v in state.get("train_loss", [])]
        self._fitted = bool(state["fitted"])


@register
class LtdGcnPredictor(NetForecastPredictor):
    """The LTD-style DCT + GCN forecaster as a predictor (see `LtdGcn`, `ForecastPredictor`)."""

    name: ClassVar[str] = "ltd_gcn"
    config_cls: ClassVar[type[PredictorConfig]] = LtdGcnConfig
    config: LtdGcnConfig

    @classmethod
    def tiny_config(cls) -> dict[str, Any]:
        """Small options for fast tests."""
        return {"history": 5, "horizon": 8, "n_coeffs": 6, "hidden": 8, "n_blocks": 1,
                "epochs": 1, "progress": False}  # fmt: skip

    @classmethod
    def paper_config(cls) -> dict[str, Any]:
        """LTD's published sizes (Mao et al. 2019) at FST-Trans's horizon."""
        return {"horizon": 100, "hidden": 256, "n_blocks": 12, "dropout": 0.5, "lr": 5e-4}

    def _new_net(self) -> LtdGcn:
        c = self.config
        return LtdGcn(c.history + c.horizon, c.n_coeffs, c.hidden, c.n_blocks, c.dropout)
