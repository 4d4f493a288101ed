"""What PFT and GMM share: one model per motion class (start × target,
`ReachDataset.motion_classes`), aligned online to the partial reach by incremental open-end DTW.

`MotionClassPredictor` is their common online part (Pérez-D'Arpino & Shah 2015, Sec. IV,
Eqs. 5–7): every frame's negative log-likelihood at every library step of every class
(`frame_costs`, the subclass's model) advances one `OnlineDTW`; its cost divided by the number K
of observed frames is minus the time-averaged log-likelihood along the best alignment, the log
posterior of a class is ``log P(t | T(a)) - cost_t / K`` (Eq. 7 with the task-level prior of
Eq. 5), and `ClassSet` marginalizes it over starts to one probability per target.
``reset(start=s)`` restricts the classes to start s. Dropout frames (NaN) are skipped: the
alignment and the belief stay as they were.
"""

from __future__ import annotations

from abc import abstractmethod
from typing import Literal, Protocol, cast

import numpy as np

from baselines.base import Belief, Frame, Predictor, normalize_log
from baselines.dtw import OnlineDTW
from baselines.features import FeatureKind, FeatureStream, fill_gaps, trajectory_features
from human_models import Layout, ReachDataset

SmallClasses = Literal["raise", "pool"]
SMALL_CLASSES: tuple[str, ...] = ("raise", "pool")


#: fewest observed frames of a training reach that makes it a demonstration of its class
MIN_SEEN_FRAMES = 2


def check_small_classes(value: str) -> None:
    """Raise `ValueError` for an unknown ``small_classes`` option."""
    if value not in SMALL_CLASSES:
        raise ValueError(f"unknown small_classes {value!r}; expected one of {SMALL_CLASSES}")


def class_series(dataset: ReachDataset, kind: FeatureKind) -> tuple[int, list[list[np.ndarray]]]:
    """Number of motion classes of the dataset's layout and the gap-filled (T, d) feature series
    of the reaches of each class. A reach its sensor saw on fewer than `MIN_SEEN_FRAMES` frames
    (a whole reach in a tracker dropout) is no demonstration of its class and is left out."""
    layout = dataset.layout
    n_classes = layout.n_motion_classes
    classes = dataset.motion_classes()
    if np.any(classes >= n_classes):
        bad = sorted(set(dataset.starts[classes >= n_classes].tolist()))
        raise ValueError(f"reaches with start index {bad} outside layout {layout.name!r}")
    out: list[list[np.ndarray]] = [[] for _ in range(n_classes)]
    for tr, c in zip(dataset, classes, strict=True):
        features = trajectory_features(tr, layout, kind)
        if np.all(np.isfinite(features), axis=1).sum() >= MIN_SEEN_FRAMES:
            out[int(c)].append(fill_gaps(features, MIN_SEEN_FRAMES))
    return n_classes, out


def check_class_counts(
    counts: np.ndarray, layout: Layout, minimum: int, small: str, what: str
) -> None:
    """Raise `ValueError` naming the motion classes with fewer than `minimum` reaches."""
    if small == "pool":
        if counts.sum() == 0:
            raise ValueError(f"{what}: the training set has no reaches")
        return
    few = np.flatnonzero(counts < minimum)
    if few.size:
        k = layout.n_targets
        desc = ", ".join(
            f"class {c} (start {c // k}, target {c % k}): {counts[c]}" for c in few[:6]
        )
        raise ValueError(
            f"{what} needs >= {minimum} training reaches per motion class; {few.size} class(es) "
            f"have fewer: {desc}{' …' if few.size > 6 else ''}. Synthesize/record more reaches or "
            "pass small_classes='pool'"
        )


class ClassSet:
    """Bookkeeping shared by class-based predictors: class → (start, target), class priors and
    the marginalization of a class posterior to targets."""

    def __init__(self, layout: Layout, present: np.ndarray) -> None:
        k = layout.n_targets
        n = layout.n_motion_classes
        self.n_targets = k
        self.n_starts = 1 if layout.free_start else layout.n_starts
        self.class_target = np.arange(n) % k
        self.class_start = np.arange(n) // k
        self.present = np.asarray(present, dtype=bool)
        self.onehot = np.zeros((n, k))
        self.onehot[np.arange(n), self.class_target] = 1.0

    def log_prior(self, start: int | None, prior: np.ndarray | None) -> np.ndarray:
        """(C,) log prior of every class (−inf for excluded classes).

        The target prior is split evenly over the present classes of each target, so that the
        marginal target prior is `prior` (uniform when None)."""
        allowed = self.present.copy()
        if start is not None and start >= 0 and self.n_starts > 1:
            if start >= self.n_starts:
                raise ValueError(f"start {start} outside 0..{self.n_starts - 1}")
            allowed &= self.class_start == start
        tprior = np.full(self.n_targets, 1.0 / self.n_targets) if prior is None else prior
        per_target = np.bincount(self.class_target[allowed], minlength=self.n_targets)
        with np.errstate(divide="ignore"):
            share = tprior[self.class_target] / np.maximum(per_target[self.class_target], 1)
            out = np.where(allowed, np.log(share), -np.inf)
        return out

    def target_probs(self, log_post: np.ndarray) -> np.ndarray:
        """(K,) target probabilities from a (C,) class log posterior."""
        return normalize_log(log_post) @ self.onehot


def quad_features(f: np.ndarray) -> np.ndarray:
    """[vec(ffᵀ), f, 1]: a Gaussian negative log-likelihood of `f` is linear in these."""
    return np.concatenate([np.outer(f, f).ravel(), f, [1.0]])


class MotionClassOptions(Protocol):
    """The options a `MotionClassPredictor`'s config has (`PFTConfig`, `GMMConfig`)."""

    features: FeatureKind
    small_classes: SmallClasses
    max_step: int


class MotionClassPredictor(Predictor):
    """The online part of PFT and GMM (module docstring).

    A subclass builds its per-class model in `_fit` and `set_state`, then calls
    `_start_alignment(lengths)`, and gives `frame_costs`. Its config has ``features`` and
    ``max_step`` (library steps the alignment may advance per frame).
    """

    @property
    def class_options(self) -> MotionClassOptions:
        """`config`, read for the options every motion-class predictor's config has."""
        return cast(MotionClassOptions, self.config)

    def _training_series(
        self, dataset: ReachDataset, minimum: int
    ) -> tuple[list[list[np.ndarray]], np.ndarray]:
        """The gap-filled (T, d) feature series of the reaches of each motion class and their
        (C,) counts; `ValueError` when a class has fewer than `minimum` reaches (unless
        ``small_classes='pool'``)."""
        _, series = class_series(dataset, self.class_options.features)
        counts = np.array([len(s) for s in series])
        check_class_counts(
            counts, dataset.layout, minimum, self.class_options.small_classes, type(self).__name__
        )
        return series, counts

    def _start_alignment(self, lengths: np.ndarray) -> None:
        """Set up the online alignment to libraries of `lengths` (C,) steps (0: a class
        without training reaches, never predicted)."""
        layout = self.fitted_layout
        if layout is None:
            raise ValueError(f"{self.who} state needs the fitted layout")
        self._dtw = OnlineDTW(np.maximum(lengths, 1), self.class_options.max_step)
        self._classes = ClassSet(layout, lengths > 0)
        self._stream = FeatureStream(layout, self.class_options.features)

    @abstractmethod
    def frame_costs(self, f: np.ndarray) -> np.ndarray:
        """(C, L) negative log-likelihood of the feature vector `f` at every library step."""

    def _step_costs(self, f: np.ndarray) -> np.ndarray:
        """What the alignment takes for `f` (`OnlineDTW.step`): `frame_costs`, or the same
        costs flat (the classes' library steps one after the other) when a subclass has them
        so."""
        return self.frame_costs(f)

    def class_log_posterior(self) -> np.ndarray:
        """(C,) the current log posterior of every motion class (Eq. 7, unnormalized; the log
        prior before the first valid frame)."""
        return self._log_post

    def _reset(self) -> None:
        self._log_prior = self._classes.log_prior(self._start, self._prior)
        self._log_post = self._log_prior
        self._dtw.reset()
        self._stream.reset()
        self._belief = Belief(self._classes.target_probs(self._log_prior))

    def _update(self, frame: Frame) -> Belief:
        f = self._stream(frame)
        if f is None:  # dropout: skip, alignment untouched
            return self._belief
        cost = self._dtw.step(self._step_costs(f))
        self._log_post = self._log_prior - cost / self._dtw.n_steps  # Eq. 7
        self._belief = Belief(self._classes.target_probs(self._log_post))
        return self._belief
