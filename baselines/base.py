"""The predictor contract: `Frame` in, `Belief` out (docs/ARCHITECTURE.md, "Contracts").

A predictor is fitted on a `ReachDataset`, then for every test reach it is `reset` with the
layout (and optionally the start index and a task-level prior over targets) and fed one `Frame`
at a time. It never sees future frames, nor the label unless it is an upper bound
(`Predictor.uses_label`).
"""

from __future__ import annotations

import dataclasses
import os
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, ClassVar, Protocol, TypeVar

import numpy as np

from baselines import io
from human_models import Layout, ReachDataset, ReachTrajectory

if TYPE_CHECKING:
    from typing_extensions import Self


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
    out: np.ndarray = p / p.sum()
    return out


@dataclass(frozen=True)
class PredictorConfig:
    """Base of every predictor's typed config; subclasses validate in `__post_init__`."""

    def to_dict(self) -> dict[str, Any]:
        """The options as a plain dict (what a checkpoint stores)."""
        return dataclasses.asdict(self)


C = TypeVar("C", bound=PredictorConfig)


@dataclass(frozen=True)
class Pretraining:
    """What a predictor's shipped weights learned from before any task (the board's "pre-trained
    on" column; `Predictor.pretraining`).

    Attributes:
        reaches: synthesized reaches trained on.
        sets: synthesized datasets they came in (one layout and population each).
        layouts: the scenes of those sets (`human_models.layouts`).
        drawn_layouts: whether most sets used randomized copies of the scenes (drawn by
            `human_models.layouts.draw`; perturbed, in older checkpoints) rather than the
            scenes as built.
        populations: the people they were drawn from, in words.
        seeds: first and last synthesis seed of the training sets.
    """

    reaches: int
    sets: int
    layouts: tuple[str, ...]
    drawn_layouts: bool
    populations: tuple[str, ...]
    seeds: tuple[int, int]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (what a record stores)."""
        return {
            "reaches": self.reaches,
            "sets": self.sets,
            "layouts": list(self.layouts),
            "drawn_layouts": self.drawn_layouts,
            "populations": list(self.populations),
            "seeds": list(self.seeds),
        }


class Predictor(ABC):
    """The contract every predictor follows (see the module docstring).

    `fit`, `reset`, `update` and `set_label` are template methods: they check the state once
    (fitted, reset, label given) and call the hooks a subclass implements: `_fit`, `_update`
    and optionally `_reset`. Checkpoints: `save`, `load`, with the state hooks `get_state` /
    `set_state`.
    """

    #: registry name
    name: ClassVar[str] = ""
    #: the config dataclass of this predictor
    config_cls: ClassVar[type[PredictorConfig]] = PredictorConfig
    #: options added after checkpoints of this predictor were first written, with the value
    #: that reproduces those older checkpoints; `baselines.io.load_predictor` uses it for a
    #: checkpoint whose config lacks the option (the new default applies to new models only)
    legacy_defaults: ClassVar[Mapping[str, Any]] = {}
    #: named config options: ``"tiny"`` (small and fast, for tests and the quick suite) and,
    #: where the paper gives sizes, ``"paper"``; ``"default"`` (no options) is implicit
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {}
    #: True only for upper bounds (the oracle): the harness calls `set_label` after each reset
    uses_label: ClassVar[bool] = False
    #: False for training-free predictors, which may be reset without `fit`
    requires_fit: ClassVar[bool] = True

    def __init__(self, config: PredictorConfig | None = None, **kwargs: Any) -> None:
        if config is None:
            config = _make_config(self.config_cls, kwargs)
        elif kwargs:
            raise TypeError("pass either a config object or keyword arguments, not both")
        self.config = config
        self.layout: Layout | None = None
        self.fitted_layout: Layout | None = None
        #: package versions recorded in the checkpoint this predictor was loaded from
        self.checkpoint_versions: dict[str, str] = {}
        self.__fitted = False
        self.__label: int | None = None
        self._start: int | None = None
        self._prior: np.ndarray | None = None

    # -- presets ------------------------------------------------------------------------------
    @classmethod
    def preset(cls, name: str) -> dict[str, Any]:
        """A copy of the options of preset `name` (``"default"``: no options).

        Raises:
            ValueError: unknown preset (the message lists this class's presets).
        """
        if name == "default":
            return {}
        if name not in cls.presets:
            raise ValueError(
                f"{cls.__name__} has no preset {name!r}; presets: {['default', *cls.presets]}"
            )
        return dict(cls.presets[name])

    @classmethod
    def from_preset(cls, name: str, **overrides: Any) -> Self:
        """A new predictor with the options of preset `name`, updated with `overrides`."""
        return cls(**{**cls.preset(name), **overrides})

    # -- state --------------------------------------------------------------------------------
    @property
    def who(self) -> str:
        """The predictor's name in error messages (registry name, else class name)."""
        return self.name or type(self).__name__

    @property
    def is_fitted(self) -> bool:
        """Whether `fit` (or `load`) has given this predictor its fitted state."""
        return self.__fitted

    @property
    def n_targets(self) -> int:
        """Number of targets of the layout of the current reach."""
        return self.current_layout.n_targets

    @property
    def current_layout(self) -> Layout:
        """`layout`, the layout of the current reach (`RuntimeError` before `reset`)."""
        if self.layout is None:
            raise RuntimeError(f"{self.who}: call reset(layout) before update()")
        return self.layout

    @property
    def label(self) -> int | None:
        """The true target given by `set_label` for the current reach (upper bounds only)."""
        return self.__label

    def pretraining(self) -> Pretraining | None:
        """What the weights this predictor ships with (and `fit` starts from) were trained on
        before any task; None (the default) when it has no such weights. The leaderboard asks the
        built-ins only, in its own process (`leaderboard.execution.entries.Entry.pretraining`)."""
        return None

    # -- template methods ---------------------------------------------------------------------
    def fit(self, dataset: ReachDataset) -> Self:
        """Learn from training reaches (`_fit`); records the fitted layout. Returns self."""
        if not isinstance(dataset, ReachDataset):
            raise TypeError(f"{self.who}.fit needs a ReachDataset, got {type(dataset).__name__}")
        self.__fitted = False
        self.fitted_layout = dataset.layout
        self._fit(dataset)
        self.__fitted = True
        return self

    def reset(
        self,
        layout: Layout,
        *,
        start: int | None = None,
        prior: np.ndarray | None = None,
    ) -> None:
        """Start a new reach in `layout` (optionally from start index `start`, with a task-level
        prior over the K targets; a uniform one carries no information and is kept as None, so
        every predictor treats it as no prior); clears the label, then calls `_reset`."""
        self._check_fitted()
        if self.fitted_layout is not None and not self.fitted_layout.equals(layout):
            raise ValueError(
                f"{self.who} was fitted on layout {self.fitted_layout.name!r} but reset "
                f"with layout {layout.name!r}: fit it on data from this layout first"
            )
        if prior is not None:
            prior = np.asarray(prior, dtype=np.float64)
            if prior.shape != (layout.n_targets,) or np.any(prior < 0) or prior.sum() <= 0:
                raise ValueError(
                    f"prior must be a non-negative vector of length {layout.n_targets}"
                )
            prior = prior / prior.sum()
            if np.all(prior == prior[0]):
                prior = None
        self.layout = layout
        self._start = start
        self._prior = prior
        self.__label = None
        self._reset()

    def update(self, frame: Frame) -> Belief:
        """Take one new frame; return the current belief (`_update`)."""
        if self.layout is None:
            raise RuntimeError(f"{self.who}: call reset(layout) before update()")
        if self.uses_label and self.__label is None:
            raise RuntimeError(
                f"{self.who}: call set_label(target) after each reset (only the evaluation "
                "harness does this; an upper bound, not a baseline)"
            )
        return self._update(frame)

    def set_label(self, target: int) -> None:
        """Give an upper bound (`uses_label`) the true target of the reach just `reset`."""
        if not self.uses_label:
            raise TypeError(
                f"{self.who} does not take the label (uses_label is False); only upper bounds "
                "such as the oracle do"
            )
        if self.layout is None:
            raise RuntimeError(f"{self.who}: call reset(layout) before set_label()")
        if not 0 <= int(target) < self.layout.n_targets:
            raise ValueError(f"target {target} outside 0..{self.layout.n_targets - 1}")
        self.__label = int(target)

    def _check_fitted(self) -> None:
        """Raise `RuntimeError` naming the fix when a predictor that `requires_fit` is not
        fitted."""
        if self.requires_fit and not self.__fitted:
            raise RuntimeError(f"{self.who}: call fit(dataset) or load(path) first")

    # -- hooks --------------------------------------------------------------------------------
    @abstractmethod
    def _fit(self, dataset: ReachDataset) -> None:
        """Learn the fitted state from `dataset` (`self.fitted_layout` is its layout)."""

    def _reset(self) -> None:  # noqa: B027 - optional hook, no-op
        """Prepare a new reach (`self.layout`, `self._start`, `self._prior` are set)."""

    @abstractmethod
    def _update(self, frame: Frame) -> Belief:
        """The belief after `frame` (reset was called, and the label given if `uses_label`)."""

    # -- checkpoints --------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the fitted predictor to `path` (``.npz``; see `baselines.io`)."""
        self._check_fitted()
        return io.save_predictor(self, Path(path))

    @classmethod
    def load(cls, path: str | os.PathLike[str], *, layout: Layout | None = None) -> Self:
        """Read a predictor written by `save` (`layout`: it must have been fitted on it)."""
        pred = io.load_predictor(Path(path), layout=layout)
        if not isinstance(pred, cls):
            raise TypeError(f"{path} holds a {type(pred).__name__}, not a {cls.__name__}")
        return pred

    def restore(self, state: dict[str, Any], fitted_layout: Layout | None) -> None:
        """Take a saved state (`set_state`) and the layout it was fitted on; marks the
        predictor fitted."""
        self.fitted_layout = fitted_layout
        self.set_state(state)
        self.__fitted = True

    def get_state(self) -> dict[str, Any]:
        """Fitted state as a dict of numpy arrays / JSON values (for `save`)."""
        return {}

    def set_state(self, state: dict[str, Any]) -> None:  # noqa: B027 - optional hook, no-op
        """Inverse of `get_state`."""


def _make_config(config_cls: type[C], kwargs: Mapping[str, Any]) -> C:
    """Build a config from keyword arguments; an unknown name raises `ValueError` listing the
    allowed ones."""
    allowed = [f.name for f in dataclasses.fields(config_cls)]
    unknown = sorted(set(kwargs) - set(allowed))
    if unknown:
        raise ValueError(
            f"unknown option(s) {unknown} for {config_cls.__name__}; allowed: {allowed}"
        )
    return config_cls(**kwargs)


class BeliefSource(Protocol):
    """What a commit policy reads beliefs from (`baselines.wrappers.ThresholdCommit`): a
    `Predictor`, or a stand-in with its ``reset``/``update`` (a sandboxed predictor, a replay of
    beliefs already streamed)."""

    def reset(
        self, layout: Layout, *, start: int | None = None, prior: np.ndarray | None = None
    ) -> None:
        """Start a new reach in `layout`."""

    def update(self, frame: Frame) -> Belief:
        """The belief after `frame`."""
        ...


__all__ = [
    "Belief",
    "BeliefSource",
    "Frame",
    "Predictor",
    "PredictorConfig",
    "Pretraining",
    "frames_of",
    "normalize_log",
]
