"""The predictor contract (DESIGN.md): `Frame` in, `Belief` out, and the registry.

A predictor is fitted on a `ReachDataset`, then for every test reach it is `reset` with the
layout (and optionally the start index and a task-level prior over targets) and fed one `Frame`
at a time. It never sees the label or future frames.
"""

from __future__ import annotations

import dataclasses
import os
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, TypeVar

import numpy as np

from human_models import Layout, ReachDataset, ReachTrajectory


@dataclass(frozen=True)
class Frame:
    """One new observation.

    Attributes:
        t: time in seconds since the reach's first frame.
        hand: (3,) hand position in metres, world frame; all-NaN for a dropout frame.
        joints: (13, 3) skeleton in metres (order `human_models.JOINT_NAMES`) or None.
        arm_angles: (6,) arm angles in radians or None.
    """

    t: float
    hand: np.ndarray
    joints: np.ndarray | None = None
    arm_angles: np.ndarray | None = None

    @property
    def is_dropout(self) -> bool:
        """True when the hand position is missing (NaN)."""
        return not bool(np.all(np.isfinite(self.hand)))


def frames_of(traj: ReachTrajectory) -> list[Frame]:
    """The frames of a trajectory, in order (what a predictor is streamed)."""
    out = []
    for i in range(len(traj)):
        out.append(
            Frame(
                t=float(traj.t[i] - traj.t[0]),
                hand=traj.hand[i],
                joints=None if traj.joints is None else traj.joints[i],
                arm_angles=None if traj.arm_angles is None else traj.arm_angles[i],
            )
        )
    return out


@dataclass(frozen=True)
class Belief:
    """A predictor's belief after one update.

    Attributes:
        probs: (K,) probability of each target; finite, non-negative, sums to 1.
        mean: optional (2,) or (3,) continuous target estimate in metres, world frame (HINT).
        precision: optional (2, 2) or (3, 3) precision of `mean` in 1/m² (HINT).
        forecast: optional (F, 13, 3) forecast of future joints in metres (FST-Trans), or
            (F, 3) future hand positions.
    """

    probs: np.ndarray
    mean: np.ndarray | None = None
    precision: np.ndarray | None = None
    forecast: np.ndarray | None = None

    def __post_init__(self) -> None:
        p = np.asarray(self.probs, dtype=np.float64)
        object.__setattr__(self, "probs", p)

    @property
    def top(self) -> int:
        """Index of the most probable target."""
        return int(np.argmax(self.probs))

    def validate(self, n_targets: int) -> None:
        """Raise `ValueError` naming the problem when `probs` breaks the contract."""
        p = self.probs
        if p.shape != (n_targets,):
            raise ValueError(
                f"Belief.probs has shape {p.shape}, expected ({n_targets},): one entry per target"
            )
        if not np.all(np.isfinite(p)):
            raise ValueError("Belief.probs has NaN or inf entries; return a finite distribution")
        if np.any(p < 0):
            raise ValueError("Belief.probs has negative entries")
        if abs(float(p.sum()) - 1.0) > 1e-6:
            raise ValueError(f"Belief.probs sums to {p.sum():.6g}, not 1: normalize it")


def normalize_log(logp: np.ndarray) -> np.ndarray:
    """Probabilities from unnormalized log-probabilities (stable softmax)."""
    logp = np.asarray(logp, dtype=np.float64)
    m = np.max(logp)
    if not np.isfinite(m):
        return np.full(logp.shape, 1.0 / logp.size)
    p = np.exp(logp - m)
    return p / p.sum()


@dataclass(frozen=True)
class PredictorConfig:
    """Base of every predictor's typed config; subclasses validate in `__post_init__`."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


C = TypeVar("C", bound=PredictorConfig)


class Predictor(ABC):
    """The contract every predictor follows (see the module docstring)."""

    #: registry name
    name: ClassVar[str] = ""
    #: the config dataclass of this predictor
    config_cls: ClassVar[type[PredictorConfig]] = PredictorConfig
    #: options added after checkpoints of this predictor were first written, with the value
    #: that reproduces those older checkpoints; `baselines.io.load_predictor` uses it for a
    #: checkpoint whose config lacks the option (the new default applies to new models only)
    legacy_defaults: ClassVar[dict[str, Any]] = {}

    def __init__(self, config: PredictorConfig | None = None, **kwargs: Any) -> None:
        if config is None:
            config = make_config(self.config_cls, kwargs)
        elif kwargs:
            raise TypeError("pass either a config object or keyword arguments, not both")
        self.config = config
        self.layout: Layout | None = None
        self.fitted_layout: Layout | None = None

    @property
    def n_targets(self) -> int:
        if self.layout is None:
            raise RuntimeError(f"{type(self).__name__}: call reset(layout) before update()")
        return self.layout.n_targets

    @abstractmethod
    def fit(self, dataset: ReachDataset) -> Predictor:
        """Learn from training reaches; returns self."""

    def reset(
        self,
        layout: Layout,
        *,
        start: int | None = None,
        prior: np.ndarray | None = None,
    ) -> None:
        """Start a new reach in `layout` (optionally from start index `start`, with a task-level
        prior over the K targets)."""
        if self.fitted_layout is not None and not self.fitted_layout.equals(layout):
            raise ValueError(
                f"{type(self).__name__} was fitted on layout {self.fitted_layout.name!r} but reset "
                f"with layout {layout.name!r}: fit it on data from this layout first"
            )
        if prior is not None:
            prior = np.asarray(prior, dtype=np.float64)
            if prior.shape != (layout.n_targets,) or np.any(prior < 0) or prior.sum() <= 0:
                raise ValueError(
                    f"prior must be a non-negative vector of length {layout.n_targets}"
                )
            prior = prior / prior.sum()
        self.layout = layout
        self._start = start
        self._prior = prior

    @abstractmethod
    def update(self, frame: Frame) -> Belief:
        """Take one new frame; return the current belief."""

    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the fitted predictor to `path` (see `baselines.io`)."""
        from baselines.io import save_predictor

        return save_predictor(self, Path(path))

    @classmethod
    def load(cls, path: str | os.PathLike[str]) -> Predictor:
        """Read a predictor written by `save`."""
        from baselines.io import load_predictor

        pred = load_predictor(Path(path))
        if not isinstance(pred, cls):
            raise TypeError(f"{path} holds a {type(pred).__name__}, not a {cls.__name__}")
        return pred

    # -- state for save/load: subclasses override -----------------------------------------
    def get_state(self) -> dict[str, Any]:
        """Fitted state as a dict of numpy arrays / JSON values (for `save`)."""
        return {}

    def set_state(self, state: dict[str, Any]) -> None:  # noqa: B027 - optional hook, no-op
        """Inverse of `get_state`."""


def make_config(config_cls: type[C], kwargs: dict[str, Any]) -> C:
    """Build a config from keyword arguments; an unknown name raises `ValueError` listing the
    allowed ones."""
    allowed = [f.name for f in dataclasses.fields(config_cls)]
    unknown = sorted(set(kwargs) - set(allowed))
    if unknown:
        raise ValueError(
            f"unknown option(s) {unknown} for {config_cls.__name__}; allowed: {allowed}"
        )
    return config_cls(**kwargs)


_REGISTRY: dict[str, type[Predictor]] = {}


def register(cls: type[Predictor]) -> type[Predictor]:
    """Class decorator adding a predictor to the registry under `cls.name`."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} needs a non-empty `name` to be registered")
    if cls.name in _REGISTRY and _REGISTRY[cls.name] is not cls:
        raise ValueError(f"a predictor named {cls.name!r} is already registered")
    _REGISTRY[cls.name] = cls
    return cls


def registry() -> dict[str, type[Predictor]]:
    """Name -> class of every registered predictor (a copy)."""
    return dict(_REGISTRY)


def available() -> list[str]:
    """Names of the registered predictors, sorted."""
    return sorted(_REGISTRY)


def make(name: str, **config: Any) -> Predictor:
    """A new, unfitted predictor `name` with config options `config`."""
    try:
        cls = _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown predictor {name!r}; available: {available()}") from None
    return cls(**config)


PredictorFactory = Callable[[], Predictor]
