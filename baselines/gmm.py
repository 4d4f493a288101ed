"""GMM: one Gaussian mixture per motion class over (phase, features) (Mainprice & Berenson, IROS
2013), with the improvements the PFT paper lists (Pérez-D'Arpino & Shah 2015, Sec. V-D): EM seeded
by k-means, a covariance regularizer, BIC to choose the number of components, DTW for temporal
alignment, and the precomputation of everything known in advance (inverse covariances, log
determinants).

Training: each class's reaches are aligned to the class medoid with full DTW; every frame gets the
phase τ ∈ [0, 1] of the medoid step it matches, and a `sklearn.mixture.GaussianMixture` is fitted
to the points (τ·time_scale, f) for 1..max_components components, keeping the lowest BIC.

Online: the mixture's negative log density is evaluated at the new frame f for the phase τ_j of
every medoid step j (a cost (C, L)), and the same incremental open-end DTW as PFT aligns the
partial reach with each class — the likelihood of the partial reach is the time average of the
log density along the best alignment (as in Eq. 7 of the PFT paper). Cost per frame grows with the
number of components; `max_components` trades accuracy against runtime (PFT Fig. 8 compares the
two "for similar runtime").
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from baselines.base import PredictorConfig
from baselines.dtw import align_to_reference, medoid_index
from baselines.features import FeatureKind, check_feature_kind
from baselines.motion_classes import (
    MotionClassPredictor,
    SmallClasses,
    check_small_classes,
    quad_features,
)
from baselines.registry import register
from human_models import ReachDataset


@dataclass(frozen=True)
class GMMConfig(PredictorConfig):
    """Options of `GMM`.

    Attributes:
        features: ``hand`` (targets' frame) or ``arm`` (six arm DOFs), as for PFT.
        max_components: BIC chooses 1..max_components components per class (PFT Sec. V-D);
            small values keep the runtime comparable to PFT's.
        reg_covar: added to the covariance diagonals by scikit-learn (the "regularizer to avoid
            singularities", PFT Sec. V-D), feature units squared.
        time_scale: the phase coordinate is τ·time_scale (τ ∈ [0, 1]); 0.3 gives the phase a
            spread comparable to the hand's workspace in metres.
        max_step: library steps per frame of the online alignment (as PFT).
        max_fit_points: frames per class given to EM (evenly subsampled).
        small_classes: ``raise`` (default) when a motion class has fewer than two training
            reaches; ``pool`` fits what there is (a single reach still gives a mixture over its
            frames) and leaves classes without reaches out (never predicted), as PFT does.
        seed: seed of k-means/EM.
    """

    features: FeatureKind = "hand"
    max_components: int = 5
    reg_covar: float = 1e-4
    time_scale: float = 0.3
    max_step: int = 2
    max_fit_points: int = 800
    small_classes: SmallClasses = "raise"
    seed: int = 0

    def __post_init__(self) -> None:
        check_feature_kind(self.features)
        check_small_classes(self.small_classes)
        if self.max_components < 1 or self.max_step < 1 or self.max_fit_points < 10:
            raise ValueError("max_components, max_step >= 1 and max_fit_points >= 10 required")
        if not self.reg_covar > 0 or not self.time_scale > 0:
            raise ValueError("reg_covar and time_scale must be > 0")


def fit_mixture(points: np.ndarray, cfg: GMMConfig) -> GaussianMixture:
    """The mixture of 1..``max_components`` full-covariance components (at most one per 2·d
    points) with the lowest BIC, EM seeded by k-means (PFT Sec. V-D)."""
    n_max = max(1, min(cfg.max_components, len(points) // (2 * points.shape[1])))
    best, best_bic = None, np.inf
    for k in range(1, n_max + 1):
        gm = GaussianMixture(
            n_components=k,
            covariance_type="full",
            reg_covar=cfg.reg_covar,
            init_params="kmeans",
            random_state=cfg.seed,
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gm.fit(points)
        bic = gm.bic(points)
        if bic < best_bic:
            best, best_bic = gm, bic
    assert best is not None
    return best


def phase_points(series: list[np.ndarray], cfg: GMMConfig) -> tuple[np.ndarray, int]:
    """The points (τ·time_scale, f) of one class's reaches, τ the phase of the medoid step each
    frame matches (at most ``max_fit_points``, evenly subsampled), and the medoid's length."""
    ref = series[medoid_index(series)]
    pts = np.concatenate(
        [np.column_stack([align_to_reference(s, ref)[1] * cfg.time_scale, s]) for s in series]
    )
    if len(pts) > cfg.max_fit_points:
        pts = pts[np.linspace(0, len(pts) - 1, cfg.max_fit_points).astype(int)]
    return pts, len(ref)


@register
class GMM(MotionClassPredictor):
    """Gaussian mixture models over (phase, features) with DTW alignment (module docstring)."""

    name: ClassVar[str] = "gmm"
    config_cls: ClassVar[type[PredictorConfig]] = GMMConfig
    config: GMMConfig
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        "tiny": {"max_components": 2, "max_fit_points": 200}
    }

    def _fit(self, dataset: ReachDataset) -> None:
        cfg = self.config
        series, counts = self._training_series(dataset, 2)
        n_classes = len(series)
        d = series[int(np.argmax(counts))][0].shape[1] + 1
        m = cfg.max_components
        lengths = np.zeros(n_classes, dtype=np.int64)
        means = np.zeros((n_classes, m, d))
        precs = np.tile(np.eye(d), (n_classes, m, 1, 1))
        logw = np.full((n_classes, m), -np.inf)
        for c in range(n_classes):
            if not series[c]:  # pooled mode: a class without training reaches is left out
                continue
            pts, lengths[c] = phase_points(series[c], cfg)
            gm = fit_mixture(pts, cfg)
            k = gm.n_components
            means[c, :k] = gm.means_
            precs[c, :k] = gm.precisions_
            logw[c, :k] = np.log(gm.weights_)
        self._set_model(means, precs, logw, lengths)

    def _set_model(
        self, means: np.ndarray, precs: np.ndarray, logw: np.ndarray, lengths: np.ndarray
    ) -> None:
        self._means, self._precs, self._logw, self._lengths = means, precs, logw, lengths
        c, m, d = means.shape
        f = d - 1
        ts = self.config.time_scale
        # −log N(z; μ, Λ⁻¹) = ½ zᵀΛz − (Λμ)·z + ½ μᵀΛμ + ½ (d log 2π − log|Λ|), z = (τ', f),
        # τ' = τ·time_scale. Split into a τ'² term, a τ'·(·) term and a τ'-free term, each linear
        # in [vec(ffᵀ), f, 1] so one frame costs two matrix–vector products.
        lm = np.einsum("cmij,cmj->cmi", precs, means)
        _, logdet = np.linalg.slogdet(precs)
        const = 0.5 * np.einsum("cmi,cmi->cm", means, lm) + 0.5 * (d * np.log(2 * np.pi) - logdet)
        const = const - np.where(np.isfinite(logw), logw, 0.0)
        q = f * f + f + 1
        e = np.zeros((c, m, q))  # τ'-free part
        e[..., : f * f] = 0.5 * precs[..., 1:, 1:].reshape(c, m, f * f)
        e[..., f * f : f * f + f] = -lm[..., 1:]
        e[..., -1] = const
        b = np.zeros((c, m, q))  # coefficient of τ'
        b[..., f * f : f * f + f] = precs[..., 0, 1:]
        b[..., -1] = -lm[..., 0]
        self._e = e.reshape(c * m, q)
        self._b = b.reshape(c * m, q)
        self._a = 0.5 * precs[..., 0, 0]  # coefficient of τ'², (C, M)
        self._active = np.isfinite(logw)
        ll = int(lengths.max())
        tau = np.arange(ll)[None, :] / np.maximum(lengths[:, None] - 1, 1) * ts  # (C, L)
        self._tau = tau[:, None, :]  # (C, 1, L)
        self._tau2 = (tau**2)[:, None, :]
        self._n_classes, self._n_comp = c, m
        self._start_alignment(lengths)

    def frame_costs(self, f: np.ndarray) -> np.ndarray:
        """(C, L) −log p(τ_j, f | class) at the phase of every medoid step."""
        phi = quad_features(f)
        c, m = self._n_classes, self._n_comp
        e = (self._e @ phi).reshape(c, m, 1)
        b = (self._b @ phi).reshape(c, m, 1)
        nll = self._a[..., None] * self._tau2 + b * self._tau + e  # (C, M, L)
        nll = np.where(self._active[..., None], nll, np.inf)
        lo = nll.min(axis=1, keepdims=True)
        absent = ~np.isfinite(lo[:, 0])  # (C, L): classes left out (no training reaches)
        lo = np.where(absent[:, None], 0.0, lo)
        with np.errstate(divide="ignore"):
            out = lo[:, 0] - np.log(np.exp(lo - nll).sum(axis=1))
        return np.where(absent, np.inf, out)

    @property
    def n_components(self) -> np.ndarray:
        """(C,) number of mixture components BIC chose for each class."""
        return self._active.sum(axis=1)

    def get_state(self) -> dict[str, Any]:
        return {
            "means": self._means,
            "precisions": self._precs,
            "log_weights": self._logw,
            "lengths": self._lengths,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self._set_model(
            np.asarray(state["means"], dtype=np.float64),
            np.asarray(state["precisions"], dtype=np.float64),
            np.asarray(state["log_weights"], dtype=np.float64),
            np.asarray(state["lengths"], dtype=np.int64),
        )
