"""The options of `PopNet` (measured effects in ``docs/results_popnet.md``)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from baselines.base import PredictorConfig

FilterKind = Literal["kalman", "raw"]
FILTER_KINDS: tuple[str, ...] = get_args(FilterKind)
HeadKind = Literal["tokens", "fixed"]
HEAD_KINDS: tuple[str, ...] = get_args(HeadKind)
WeightsSource = Literal["shipped", "train"]
WEIGHTS_SOURCES: tuple[str, ...] = get_args(WeightsSource)


@dataclass(frozen=True)
class PopNetConfig(PredictorConfig):
    """Options of `PopNet`.

    Attributes:
        weights: ``shipped``: `fit` loads the population-trained network shipped with the
            package (``baselines/weights/popnet_default.npz``) and only calibrates it on the
            given reaches; ``train``: `fit` trains a new network on the given reaches for
            `steps` steps (the ``scratch`` preset; ablations), then calibrates it.
        hidden: units of the GRU over the hand's motion.
        scorer_sizes: widths of the tanh layers of the per-target scorer.
        head: ``tokens``: one shared scorer reads every target's geometry (any K, any layout);
            ``fixed``: a K-way linear head on the hand's features (one layout; an ablation).
        n_fixed: K of the ``fixed`` head (set from the training layout when None).
        tick_s: the GRU's clock, seconds (it steps on this clock, whatever the frame rate).
        scale_m: length unit of the network's inputs, metres.
        filter: ``kalman`` (constant-velocity Kalman filter with outlier gating) or ``raw``
            (frame differences; an ablation).
        noise_m: measurement noise std of the Kalman filter, metres per axis.
        accel_psd: white-acceleration spectral density of the Kalman filter, m²/s³.
        gate_chi2: innovations above this χ² (3 dof) are outliers, skipped (at most
            `max_rejects` frames in a row).
        max_rejects: consecutive rejected frames after which the filter accepts again.
        calibrate: fit a temperature on the training reaches in `fit` (weights frozen).
        steps: gradient steps of `PopNet.pretrain` and of ``weights="train"``.
        batch_size: reaches per step; frames_per_reach: frames per reach in the loss.
        lr: Adam learning rate (cosine-decayed to 5 % over `steps`).
        seed: seed of the weight initialization and the batches.
        progress: show a tqdm progress bar while training.
        pretrain_sets: synthesized sets `PopNet.pretrain` trains on (one layout each).
        pretrain_reaches: reaches per pretraining set (at least one per motion class).
    """

    weights: WeightsSource = "shipped"
    hidden: int = 64
    scorer_sizes: tuple[int, ...] = (64, 64)
    head: HeadKind = "tokens"
    n_fixed: int | None = None
    tick_s: float = 1.0 / 30.0
    scale_m: float = 0.3
    filter: FilterKind = "kalman"
    # 1 cm: between the 0.5 mm of vicon120 and the 1.8 cm of mediapipe30 (human_models.sensors)
    noise_m: float = 0.01
    # Minimum-jerk reaches of 0.3–0.9 m in ~1 s peak at ~6 m/s² (5.77·D/T², Flash & Hogan 1985)
    accel_psd: float = 20.0
    # χ²(3) 99.9 % quantile
    gate_chi2: float = 16.27
    max_rejects: int = 3
    calibrate: bool = True
    # the shipped budget (with pretrain_sets = 160): under 15 min on two shared cores; 240 sets
    # and 6000 steps took 24 min there (docs/results_popnet.md)
    steps: int = 4000
    batch_size: int = 32
    frames_per_reach: int = 16
    lr: float = 3e-3
    seed: int = 0
    progress: bool = False
    pretrain_sets: int = 160
    pretrain_reaches: int = 150

    def __post_init__(self) -> None:
        if self.weights not in WEIGHTS_SOURCES:
            raise ValueError(f"unknown weights {self.weights!r}; expected one of {WEIGHTS_SOURCES}")
        if self.head not in HEAD_KINDS:
            raise ValueError(f"unknown head {self.head!r}; expected one of {HEAD_KINDS}")
        if self.filter not in FILTER_KINDS:
            raise ValueError(f"unknown filter {self.filter!r}; expected one of {FILTER_KINDS}")
        v = self.scorer_sizes
        if isinstance(v, int) or not all(isinstance(n, int) and n >= 1 for n in v):
            raise ValueError(f"PopNetConfig.scorer_sizes must be positive ints, got {v!r}")
        object.__setattr__(self, "scorer_sizes", tuple(int(n) for n in v))
        for name in (
            "hidden",
            "steps",
            "batch_size",
            "frames_per_reach",
            "max_rejects",
            "pretrain_sets",
            "pretrain_reaches",
        ):
            n = getattr(self, name)
            if not isinstance(n, int) or n < 1:
                raise ValueError(f"PopNetConfig.{name} must be a positive int, got {n!r}")
        if self.n_fixed is not None and (not isinstance(self.n_fixed, int) or self.n_fixed < 2):
            raise ValueError(
                f"PopNetConfig.n_fixed must be None or an int >= 2, got {self.n_fixed!r}"
            )
        for name in ("tick_s", "scale_m", "noise_m", "accel_psd", "gate_chi2", "lr"):
            x = getattr(self, name)
            if not (isinstance(x, int | float) and math.isfinite(x) and x > 0):
                raise ValueError(f"PopNetConfig.{name} must be a finite number > 0, got {x!r}")
        if self.weights == "shipped" and (self.head != "tokens" or not self._default_net()):
            raise ValueError(
                "weights='shipped' needs the shipped network's shape (head='tokens' and the "
                "default hidden, scorer_sizes, tick_s, scale_m, filter); pass weights='train' "
                "to train another network"
            )

    def _default_net(self) -> bool:
        d = PopNetConfig.__dataclass_fields__
        return all(getattr(self, k) == d[k].default for k in NET_FIELDS)


#: options that shape the network and its inputs (a shipped network fixes them)
NET_FIELDS: tuple[str, ...] = ("hidden", "scorer_sizes", "tick_s", "scale_m", "filter")
