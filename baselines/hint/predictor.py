"""`HintPredictor`: HINT's network as a streaming intent predictor (see `baselines.hint`).

Units: metres, world frame; `Belief.precision` in 1/m².
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from baselines.base import Belief, Frame, Predictor, PredictorConfig, normalize_log
from baselines.determinism import deterministic
from baselines.features import targets_origin
from baselines.hint.config import HintConfig
from baselines.hint.net import HintNet, precision_average, precision_average_step
from baselines.io import load_weights
from baselines.registry import register
from human_models import Layout, ReachDataset


def default_scale_m(layout: Layout) -> float:
    """RMS distance (metres) of the layout's targets from their centroid in the (x, y) plane."""
    xy = np.asarray(layout.targets, dtype=np.float64)[:, :2]
    return float(np.sqrt(np.mean(np.sum((xy - xy.mean(0)) ** 2, axis=1))))


@register
class HintPredictor(Predictor):
    """HINT (see the module docstring): continuous (x, y) target estimate with a precision.

    `Belief.mean` is the averaged estimate (x, y) in metres, world frame; `Belief.precision` its
    2×2 precision in 1/m²; `Belief.probs` the softmax over the K targets of the log-density of
    N(mean, Σ) at the target centres (x, y), with Σ⁻¹ = √det(precision)·I (``probs="isotropic"``,
    argmax = Euclidean-nearest target, the paper's rule) or the full precision
    (``probs="mahalanobis"``), plus the log of the task prior when `reset` is given one. Before
    the first valid frame the belief is uniform (or the prior) with no mean.
    """

    name: ClassVar[str] = "hint"
    config_cls: ClassVar[type[PredictorConfig]] = HintConfig
    #: checkpoints written before the hand skip connection existed have none
    legacy_defaults: ClassVar[Mapping[str, Any]] = {"hand_residual": False}
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        # a very small, fast model (contract tests, the quick suite)
        "tiny": {
            "encoder_sizes": (8,),
            "lstm_size": 8,
            "head_sizes": (8, 8),
            "precision_sizes": (4,),
            "epochs": 2,
            "batch_size": 8,
            "progress": False,
        },
    }
    config: HintConfig

    def __init__(self, config: HintConfig | None = None, **kwargs: Any) -> None:
        super().__init__(config, **kwargs)
        self.net: HintNet | None = None
        self.origin: np.ndarray | None = None  # (3,) metres, world
        self.scale_m: float | None = None
        self.loss_history: list[float] = []
        self._state: tuple[torch.Tensor, torch.Tensor] | None = None
        self._p: torch.Tensor | None = None
        self._lam: torch.Tensor | None = None
        self._belief: Belief | None = None
        self._first: torch.Tensor | None = None  # first valid normalized hand of the reach

    # -- normalization ------------------------------------------------------------------------
    def _check_fitted(self) -> None:
        self._fitted_parts()

    def _fitted_parts(self) -> tuple[HintNet, np.ndarray, float]:
        if self.net is None or self.origin is None or self.scale_m is None:
            raise RuntimeError(f"{self.who}: call fit(dataset) or load(path) first")
        return self.net, self.origin, self.scale_m

    def _normalize_hand(self, hand: np.ndarray) -> np.ndarray:
        _, origin, scale = self._fitted_parts()
        return ((np.asarray(hand, dtype=np.float64) - origin) / scale).astype(np.float32)

    def _to_world(self, p: np.ndarray, lam: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _, origin, scale = self._fitted_parts()
        mean = origin[:2] + scale * np.asarray(p, dtype=np.float64)
        return mean, np.asarray(lam, dtype=np.float64) / scale**2

    # -- training -----------------------------------------------------------------------------
    def _sequences(self, dataset: ReachDataset) -> tuple[list[np.ndarray], np.ndarray]:
        """Normalized valid-frame hand sequences (each (T_i, 3), truncated to max_len) and (N, 2)
        normalized targets. A reach without a valid hand frame (a whole reach in a tracker
        dropout) is no demonstration and is left out; with none left, ``ValueError``."""
        xs, ys = [], []
        targets = np.asarray(dataset.layout.targets, dtype=np.float64)
        for tr in dataset:
            keep = np.all(np.isfinite(tr.hand), axis=1)
            if not keep.any():
                continue
            xs.append(self._normalize_hand(tr.hand[keep][: self.config.max_len]))
            ys.append((targets[tr.target, :2] - self.origin[:2]) / self.scale_m)  # type: ignore[index]
        if not xs:
            raise ValueError("no training reach has a valid hand frame; check the dataset")
        return xs, np.asarray(ys, dtype=np.float32)

    def _forward(
        self,
        x: torch.Tensor,
        state: tuple[torch.Tensor, torch.Tensor] | None = None,
        first: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """The network on normalized hands `x` (B, T, 3), padded at the end; `first` (B, 1, 3)
        is the reach's first valid normalized hand (default: ``x[:, :1]``), read with
        ``inputs="hand_start"``."""
        net, _, _ = self._fitted_parts()
        if self.config.inputs == "hand":
            return net(x, state)
        first = x[:, :1] if first is None else first
        return net(x - first, state, x)

    def _new_net(self) -> HintNet:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.config.seed)
            return HintNet(self.config)

    @deterministic()
    def _fit(self, dataset: ReachDataset) -> None:
        """Train on `dataset` (deterministic for `config.seed`).

        Loss: the squared error ‖p_t − target‖² of the Precision-Averaged estimate, in normalized
        units, averaged over every valid frame t of every reach of a batch (HINT Sec. 2: "the
        squared error between the predicted and the actual target position", applied at all steps
        so that the estimate is good throughout the reach). Sequences of a batch are padded at the
        end and the padding masked out of the loss (the LSTM and Eq. 1 are causal, so padding
        never changes an earlier output). Per-epoch mean losses go to `loss_history`.
        """
        from tqdm.auto import tqdm

        if len(dataset) == 0:
            raise ValueError("cannot fit HintPredictor on an empty dataset")
        cfg = self.config
        layout = dataset.layout
        self.origin = targets_origin(layout)
        self.scale_m = float(cfg.scale_m) if cfg.scale_m is not None else default_scale_m(layout)
        if not self.scale_m > 0:
            raise ValueError(f"layout {layout.name!r} gives scale 0; pass scale_m=...")
        self.net = self._new_net()
        xs, ys = self._sequences(dataset)
        n = len(xs)
        rng = np.random.default_rng(cfg.seed)
        opt = torch.optim.Adam(self.net.parameters(), lr=cfg.lr)
        self.loss_history = []
        bar = tqdm(range(cfg.epochs), desc="hint", disable=not cfg.progress, leave=False)
        for _ in bar:
            order = rng.permutation(n)
            total, count = 0.0, 0
            for b0 in range(0, n, cfg.batch_size):
                idx = order[b0 : b0 + cfg.batch_size]
                lengths = [len(xs[i]) for i in idx]
                t_max = max(lengths)
                x = np.zeros((len(idx), t_max, 3), dtype=np.float32)
                mask = np.zeros((len(idx), t_max), dtype=np.float32)
                for j, i in enumerate(idx):
                    x[j, : lengths[j]] = xs[i]
                    mask[j, : lengths[j]] = 1.0
                xt, mt = torch.from_numpy(x), torch.from_numpy(mask)
                yt = torch.from_numpy(ys[idx])
                p_new, lam_new, _ = self._forward(xt)
                p, _ = precision_average(p_new, lam_new, cfg.gamma)
                err = ((p - yt[:, None, :]) ** 2).sum(-1)
                loss = (err * mt).sum() / mt.sum()
                opt.zero_grad()
                loss.backward()
                if cfg.grad_clip > 0:
                    nn.utils.clip_grad_norm_(self.net.parameters(), cfg.grad_clip)
                opt.step()
                n_valid = int(mt.sum())
                total += loss.item() * n_valid
                count += n_valid
            self.loss_history.append(total / count)
            bar.set_postfix(loss=f"{self.loss_history[-1]:.4f}")
        bar.close()
        self.net.eval()

    # -- inference ----------------------------------------------------------------------------
    def predict_sequence(self, hand: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The whole reach in one batch: (T, 3) hand (metres, world; NaN rows = dropouts) →
        means (T, 2) in metres and precisions (T, 2, 2) in 1/m² after each frame. A dropout frame
        repeats the previous output (NaN before the first valid frame), as `update` does."""
        self._fitted_parts()
        hand = np.asarray(hand, dtype=np.float64)
        if hand.ndim != 2 or hand.shape[1] != 3:
            raise ValueError(f"hand must have shape (T, 3) in metres, got {hand.shape}")
        keep = np.all(np.isfinite(hand), axis=1)
        means = np.full((len(hand), 2), np.nan)
        precs = np.full((len(hand), 2, 2), np.nan)
        if not keep.any():
            return means, precs
        x = torch.from_numpy(self._normalize_hand(hand[keep]))[None]
        with torch.inference_mode():
            p_new, lam_new, _ = self._forward(x)
            p, lam = precision_average(p_new, lam_new, self.config.gamma)
        m, pr = self._to_world(p[0].numpy(), lam[0].numpy())
        pos = np.cumsum(keep) - 1  # index among valid frames of the latest valid frame
        seen = pos >= 0
        means[seen] = m[pos[seen]]
        precs[seen] = pr[pos[seen]]
        return means, precs

    def _reset(self) -> None:
        """Start a new reach: clears the LSTM state and the Precision Averaging state."""
        self._state = None
        self._first = None
        self._p = torch.zeros(1, 2)
        self._lam = torch.zeros(1, 2, 2)
        k = self.n_targets
        probs = self._prior if self._prior is not None else np.full(k, 1.0 / k)
        self._belief = Belief(probs=probs)

    def _update(self, frame: Frame) -> Belief:
        """One LSTM step + dense layers + one Precision Averaging step; NaN frames are skipped."""
        self._fitted_parts()
        hand = np.asarray(frame.hand, dtype=np.float64)
        if hand.shape != (3,):
            raise ValueError(f"Frame.hand must have shape (3,) in metres, got {hand.shape}")
        assert self._belief is not None and self._p is not None and self._lam is not None  # _reset
        if not np.all(np.isfinite(hand)):
            return self._belief
        x = torch.from_numpy(self._normalize_hand(hand)).view(1, 1, 3)
        if self._first is None:
            self._first = x[:, :1].clone()
        with torch.inference_mode():
            p_new, lam_new, self._state = self._forward(x, self._state, self._first)
            self._p, self._lam = precision_average_step(
                self._p, self._lam, p_new[:, 0], lam_new[:, 0], self.config.gamma
            )
        mean, prec = self._to_world(self._p[0].numpy(), self._lam[0].numpy())
        self._belief = Belief(probs=self.probs_from(mean, prec), mean=mean, precision=prec)
        return self._belief

    def probs_from(self, mean: np.ndarray, precision: np.ndarray) -> np.ndarray:
        """(K,) target distribution from the Gaussian N(mean, precision⁻¹) in the table plane.

        ``log p_k = -½ (t_k - mean)ᵀ Λ (t_k - mean) + log prior_k`` at the target centres t_k
        (x, y), softmax-normalized; Λ is √det(precision)·I for ``probs="isotropic"`` (the isotropic
        Gaussian of the same ellipse area; argmax = Euclidean-nearest target) or the full
        precision for ``probs="mahalanobis"``.
        """
        diff = self._targets_xy() - mean
        if self.config.probs == "isotropic":
            lam_iso = math.sqrt(max(float(np.linalg.det(precision)), 0.0))
            logp = -0.5 * lam_iso * np.sum(diff * diff, axis=1)
        else:
            logp = -0.5 * np.einsum("ki,ij,kj->k", diff, precision, diff)
        if self._prior is not None:
            with np.errstate(divide="ignore"):
                logp = logp + np.log(self._prior)
        return normalize_log(logp)

    def nearest_target(self, mean: np.ndarray) -> int:
        """The paper's classification rule: index of the target centre nearest (Euclidean, in the
        (x, y) plane) to the estimate `mean` (metres, world)."""
        targets_xy = self._targets_xy()
        mean = np.asarray(mean, dtype=np.float64)
        if mean.shape != (2,):
            raise ValueError(f"mean must be (x, y) in metres, shape (2,), got {mean.shape}")
        return int(np.argmin(np.linalg.norm(targets_xy - mean, axis=1)))

    def _targets_xy(self) -> np.ndarray:
        """(K, 2) target centres (x, y) of the current reach's layout, metres."""
        if self.layout is None:
            raise RuntimeError(f"{self.who}: call reset(layout) first")
        return np.asarray(self.layout.targets, dtype=np.float64)[:, :2]

    # -- checkpoints --------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Weights (float32 numpy arrays, exact), normalization and loss history."""
        net, origin, scale = self._fitted_parts()
        weights = {k: v.detach().cpu().numpy().copy() for k, v in net.state_dict().items()}
        return {
            "weights": weights,
            "origin": np.asarray(origin, dtype=np.float64),
            "scale_m": float(scale),
            "loss_history": [float(v) for v in self.loss_history],
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Inverse of `get_state`; a weight missing or of the wrong shape raises `ValueError`."""
        net = HintNet(self.config)
        load_weights(net, state["weights"])
        origin = np.asarray(state["origin"], dtype=np.float64)
        if origin.shape != (3,):
            raise ValueError(f"origin must have shape (3,), got {origin.shape}")
        self.net = net
        self.origin = origin
        self.scale_m = float(state["scale_m"])
        self.loss_history = [float(v) for v in state.get("loss_history", [])]
