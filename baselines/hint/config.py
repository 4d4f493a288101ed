"""The options of `HintPredictor` (HINT paper, Sec. 2; measured effects in
``docs/results_hint.md``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from baselines.base import PredictorConfig

ProbsKind = Literal["isotropic", "mahalanobis"]
PROBS_KINDS: tuple[str, ...] = get_args(ProbsKind)
HintInputs = Literal["hand", "hand_start"]
HINT_INPUTS: tuple[str, ...] = get_args(HintInputs)
DEVICES: tuple[str, ...] = ("cpu",)


@dataclass(frozen=True)
class HintConfig(PredictorConfig):
    """Options of `HintPredictor` (layer sizes are HINT's, Sec. 2, unless a comment says otherwise).

    Attributes:
        encoder_sizes: widths of the dense tanh layers before the LSTM.
        lstm_size: hidden units of the LSTM.
        head_sizes: widths of the dense tanh layers after the LSTM; the last one is the feature
            layer the precision branch reads (the paper's 64-unit layer).
        precision_sizes: widths of the dense tanh layers of the precision branch (its linear
            output always has 4 units).
        gamma: discount of the old estimate in Precision Averaging (Eq. 1), in (0, 1].
        min_precision: floor added to the diagonal of the Cholesky factor (normalized units), so
            Σ⁻¹ stays invertible.
        scale_m: length scale of the normalization in metres; None = RMS distance of the layout's
            targets from their centroid in the (x, y) plane.
        hand_residual: add the (normalized) hand (x, y) to the network's position output.
        inputs: what the network reads: ``hand`` (HINT Sec. 2: the hand position, normalized)
            or ``hand_start`` (an option, not the paper's: the hand relative to its first valid
            position in the reach, normalized, so the network sees the movement and not where
            a person stands; needs `hand_residual`, which then adds the absolute hand).
        probs: how `Belief.probs` is derived from the Gaussian N(mean, precision⁻¹):
            ``isotropic`` (default) uses the isotropic precision √det(Σ⁻¹)·I, so argmax probs is the
            Euclidean-nearest target (the paper's classification rule); ``mahalanobis`` uses the
            full precision (argmax = the Mahalanobis-nearest target).
        lr: Adam learning rate.
        epochs: passes over the training reaches.
        batch_size: reaches per gradient step.
        max_len: reaches longer than this many valid frames are truncated for training
            (streaming is never truncated).
        grad_clip: gradient-norm clipping threshold (0 = off).
        seed: seed of the weight initialization and of the batch order.
        progress: show a tqdm progress bar over epochs.
        device: torch device (``cpu`` only).
    """

    # HINT Sec. 2: "four dense layers, each with 128 nodes followed by a tanh".
    encoder_sizes: tuple[int, ...] = (128, 128, 128, 128)
    # HINT Sec. 2: "a recurrent LSTM layer with 128 hidden nodes".
    lstm_size: int = 128
    # HINT Sec. 2: "three dense layers with 128, 64, and 2 nodes"; the first two tanh.
    head_sizes: tuple[int, ...] = (128, 64)
    # HINT Sec. 2: "three consecutive layers, with 32, 16, and 4 nodes"; the first two tanh.
    precision_sizes: tuple[int, ...] = (32, 16)
    # Not given in the paper. 0.5 keeps a memory of 1/(1-γ) = 2 frames (67 ms at the 30 Hz of
    # HINT's depth camera): the averaged precision stays bounded (≤ 2 × the per-frame precision,
    # unlike γ = 1) and late, well-informed estimates are not diluted by early, ambiguous ones
    # (measured against 0.9 in docs/results_hint.md).
    gamma: float = 0.5
    min_precision: float = 1e-3
    scale_m: float | None = None
    probs: ProbsKind = "isotropic"
    # Not in the paper (Fig. 2 outputs the target itself; False restores it): an identity skip
    # from the hand's (x, y) to p_new, so the network predicts the target minus the hand. Same
    # layers, same function class; without it the tanh layers do not learn to follow the hand to
    # the end (measured in docs/results_hint.md).
    hand_residual: bool = True
    inputs: HintInputs = "hand"
    # Training hyper-parameters are not given in the paper; these are CPU-sized choices (the
    # default model is the paper's size).
    lr: float = 1e-3
    epochs: int = 100
    batch_size: int = 16
    max_len: int = 200
    grad_clip: float = 1.0
    seed: int = 0
    progress: bool = True
    device: str = "cpu"

    def __post_init__(self) -> None:
        for name in ("encoder_sizes", "head_sizes", "precision_sizes"):
            v = getattr(self, name)
            if isinstance(v, int) or not all(isinstance(n, int) and n >= 1 for n in v):
                raise ValueError(
                    f"HintConfig.{name} must be a sequence of positive ints, got {v!r}"
                )
            object.__setattr__(self, name, tuple(int(n) for n in v))
        if not self.head_sizes:
            raise ValueError("HintConfig.head_sizes needs at least one layer (the feature layer)")
        for name in ("lstm_size", "epochs", "batch_size", "max_len"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"HintConfig.{name} must be a positive int, got {v!r}")
        if not (0.0 < self.gamma <= 1.0):
            raise ValueError(f"HintConfig.gamma must be in (0, 1], got {self.gamma!r}")
        if not (self.min_precision > 0 and math.isfinite(self.min_precision)):
            raise ValueError(f"HintConfig.min_precision must be > 0, got {self.min_precision!r}")
        if self.scale_m is not None and not (self.scale_m > 0 and math.isfinite(self.scale_m)):
            raise ValueError(f"HintConfig.scale_m must be None or > 0 metres, got {self.scale_m!r}")
        if self.probs not in PROBS_KINDS:
            raise ValueError(f"unknown probs {self.probs!r}; expected one of {PROBS_KINDS}")
        if self.inputs not in HINT_INPUTS:
            raise ValueError(f"unknown inputs {self.inputs!r}; expected one of {HINT_INPUTS}")
        if self.inputs == "hand_start" and not self.hand_residual:
            raise ValueError(
                "HintConfig.inputs='hand_start' needs hand_residual=True (the skip connection "
                "carries the absolute hand position the relative input lacks)"
            )
        if not (self.lr > 0 and math.isfinite(self.lr)):
            raise ValueError(f"HintConfig.lr must be > 0, got {self.lr!r}")
        if self.grad_clip < 0:
            raise ValueError(f"HintConfig.grad_clip must be >= 0, got {self.grad_clip!r}")
        if self.device not in DEVICES:
            raise ValueError(f"unknown device {self.device!r}; expected one of {DEVICES}")
