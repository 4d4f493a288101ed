"""Reference predictors: kinematic extrapolation, direction of motion, chance and the oracle bound.

- `ConstantVelocity` (``constant_velocity``): MEDIRL's CM_{k=5} baseline (Mitra et al., Sec. V):
  the hand velocity over the last k frames is extrapolated along a straight line; targets close to
  the extrapolated segment are likely.
- `NearestDirection` (``nearest_direction``): the direction of the displacement since the first
  frame against the directions from there to the targets.
- `RandomPredictor` (``random``): the uniform distribution (chance level; with the tie-aware
  accuracy of `leaderboard.protocol.offline` it scores exactly 1/K).
- `Oracle` (``oracle``): reads the label through the contract's `Predictor.set_label` hook
  (``uses_label = True``). It is a bound for tests and the leaderboard, **never a baseline**.

None of these needs training (``requires_fit = False``); ``fit`` only records the layout.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from baselines.base import Belief, Frame, Predictor, PredictorConfig, normalize_log
from baselines.registry import register
from human_models import ReachDataset


class _Untrained(Predictor):
    """Predictors that need no training data: the belief starts at the prior (uniform when
    none is given)."""

    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {"tiny": {}}
    requires_fit: ClassVar[bool] = False

    def _fit(self, dataset: ReachDataset) -> None:
        """Nothing to learn (`fit` records the layout)."""

    def _reset(self) -> None:
        k = self.n_targets
        self._base = np.full(k, 1.0 / k) if self._prior is None else self._prior
        self._belief = Belief(self._base.copy())

    def _log_base(self) -> np.ndarray:
        with np.errstate(divide="ignore"):
            return np.log(self._base)


@dataclass(frozen=True)
class ConstantVelocityConfig(PredictorConfig):
    """Options of `ConstantVelocity`.

    Attributes:
        window_frames: frames over which the velocity is estimated (MEDIRL's CM_{k=5}: k = 5).
        horizon_s: how far ahead the hand is extrapolated, seconds.
        sigma_m: length scale of the target likelihood exp(−d²/2σ²), metres.
        min_speed_m_s: below this speed the belief stays at the prior.
    """

    window_frames: int = 5
    horizon_s: float = 1.0
    sigma_m: float = 0.05
    min_speed_m_s: float = 0.02

    def __post_init__(self) -> None:
        if self.window_frames < 2:
            raise ValueError(f"window_frames must be >= 2, got {self.window_frames}")
        if self.horizon_s <= 0 or self.sigma_m <= 0 or self.min_speed_m_s < 0:
            raise ValueError("horizon_s and sigma_m must be > 0, min_speed_m_s >= 0")


@register
class ConstantVelocity(_Untrained):
    """Straight-line extrapolation of the current hand velocity (MEDIRL's CM baseline).

    Likelihood of target k: exp(−d_k²/2σ²), d_k the distance from the target to the segment
    p → p + v·horizon (p the newest hand position, v the mean velocity over the window).
    """

    name: ClassVar[str] = "constant_velocity"
    config_cls: ClassVar[type[PredictorConfig]] = ConstantVelocityConfig
    config: ConstantVelocityConfig

    def _reset(self) -> None:
        super()._reset()
        self._hist_t: list[float] = []
        self._hist_p: list[np.ndarray] = []

    def _update(self, frame: Frame) -> Belief:
        if frame.is_dropout:
            return self._belief
        cfg = self.config
        self._hist_t.append(float(frame.t))
        self._hist_p.append(np.asarray(frame.hand, dtype=np.float64))
        if len(self._hist_t) > cfg.window_frames:
            self._hist_t.pop(0)
            self._hist_p.pop(0)
        if len(self._hist_t) < 2:
            return self._belief
        dt = self._hist_t[-1] - self._hist_t[0]
        v = (self._hist_p[-1] - self._hist_p[0]) / dt
        if np.linalg.norm(v) < cfg.min_speed_m_s:
            return self._belief
        p = self._hist_p[-1]
        seg = v * cfg.horizon_s
        rel = self.current_layout.targets - p
        s = np.clip(rel @ seg / float(seg @ seg), 0.0, 1.0)
        d2 = np.sum((rel - s[:, None] * seg) ** 2, axis=1)
        self._belief = Belief(normalize_log(self._log_base() - 0.5 * d2 / cfg.sigma_m**2))
        return self._belief


@dataclass(frozen=True)
class NearestDirectionConfig(PredictorConfig):
    """Options of `NearestDirection`.

    Attributes:
        kappa: concentration of the von Mises–Fisher-like likelihood exp(κ cos θ_k), θ_k the
            angle between the displacement and the direction to target k.
        min_displacement_m: below this displacement the belief stays at the prior.
    """

    kappa: float = 20.0
    min_displacement_m: float = 0.01

    def __post_init__(self) -> None:
        if self.kappa <= 0 or self.min_displacement_m < 0:
            raise ValueError("kappa must be > 0 and min_displacement_m >= 0")


@register
class NearestDirection(_Untrained):
    """Direction of the displacement since the first valid frame against the directions from
    that frame to every target (horizontal plane and height alike, metres)."""

    name: ClassVar[str] = "nearest_direction"
    config_cls: ClassVar[type[PredictorConfig]] = NearestDirectionConfig
    config: NearestDirectionConfig

    def _reset(self) -> None:
        super()._reset()
        self._origin: np.ndarray | None = None

    def _update(self, frame: Frame) -> Belief:
        if frame.is_dropout:
            return self._belief
        p = np.asarray(frame.hand, dtype=np.float64)
        if self._origin is None:
            self._origin = p
            return self._belief
        disp = p - self._origin
        n = np.linalg.norm(disp)
        if n < self.config.min_displacement_m:
            return self._belief
        to_t = self.current_layout.targets - self._origin
        cos = to_t @ disp / (np.linalg.norm(to_t, axis=1) * n + 1e-12)
        self._belief = Belief(normalize_log(self._log_base() + self.config.kappa * cos))
        return self._belief


@dataclass(frozen=True)
class RandomConfig(PredictorConfig):
    """`RandomPredictor` has no options."""


@register
class RandomPredictor(_Untrained):
    """Chance level: the prior if one is given, else the uniform distribution, at every frame."""

    name: ClassVar[str] = "random"
    config_cls: ClassVar[type[PredictorConfig]] = RandomConfig

    def _update(self, frame: Frame) -> Belief:
        return self._belief


@dataclass(frozen=True)
class OracleConfig(PredictorConfig):
    """Options of `Oracle`.

    Attributes:
        confidence: probability put on the true target (the rest spread evenly).
    """

    confidence: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.confidence <= 1.0:
            raise ValueError(f"confidence must be in (0, 1], got {self.confidence}")


@register
class Oracle(_Untrained):
    """Knows the answer: a bound for tests and the leaderboard, never a baseline.

    ``uses_label = True``: the evaluation harness (`leaderboard.protocol.offline.evaluate_offline`)
    calls `set_label(target)` after every `reset`, and `update` without it raises. The belief
    puts ``confidence`` on the label and spreads the rest evenly.
    """

    name: ClassVar[str] = "oracle"
    config_cls: ClassVar[type[PredictorConfig]] = OracleConfig
    config: OracleConfig
    uses_label: ClassVar[bool] = True

    def _update(self, frame: Frame) -> Belief:
        k = self.n_targets
        c = self.config.confidence
        p = np.full(k, (1.0 - c) / (k - 1))
        p[self.label] = c
        return Belief(p)
