r"""PFT: a library of motions with online DTW (Pérez-D'Arpino & Shah, ICRA 2015).

Library (Sec. III, Eqs. 3–4): for every motion class $t$ (start × target, `ReachDataset.
motion_classes`; one class per target with free starts) the training reaches are aligned with
full DTW to the class medoid, and each library step $k$ stores the mean $\mu_t[k]$ and the
covariance $\Sigma_t[k]$ of the aligned features (Eq. 4, plus a ridge ``reg_covar``·I so that
$\Sigma$ is invertible with few demonstrations). The quantities of Eq. 7 known in advance are
precomputed: $g = \log\big((2\pi)^{N_f/2}\,|\Sigma|^{1/2}\big)$ and $h = \Sigma^{-1}$ (Sec. IV).
For speed the Gaussian negative log-likelihood of a frame $f$ at every library step of every
class is one matrix–vector product: with $\delta = f - \mu$,

$$\tfrac12\,\delta^\top\Sigma^{-1}\delta + g
  = \tfrac12\,\Sigma^{-1} : f f^\top - (\Sigma^{-1}\mu)\cdot f
  + \big(\tfrac12\,\mu^\top\Sigma^{-1}\mu + g\big).$$

Online (Sec. IV, Eqs. 5–7): an incremental open-end DTW (asymmetric step pattern: every observed
frame matched to one library step, the library advancing 0..``max_step`` steps per frame) aligns
the partial reach to every class at once; the class posterior of Eq. 7 is marginalized over
starts (`baselines.motion_classes.MotionClassPredictor`, shared with GMM).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from baselines.base import PredictorConfig
from baselines.dtw import align_to_reference, medoid_index
from baselines.features import FEATURE_DIMS, FeatureKind, check_feature_kind
from baselines.motion_classes import (
    MotionClassPredictor,
    SmallClasses,
    check_small_classes,
)
from baselines.registry import register
from human_models import ReachDataset


@dataclass(frozen=True)
class PFTConfig(PredictorConfig):
    """Options of `PFT`.

    Attributes:
        features: ``hand`` — hand position in the targets' frame (PFT Sec. III; the features of
            Fig. 5) —, ``hand_start`` — hand position relative to its first valid position in
            the reach (the "dynamic" reference system Sec. III allows) — or ``arm`` — the six
            arm DOFs (PFT Sec. V-B, Fig. 6b right).
        reg_covar: ridge added to every per-step covariance, in feature units squared (1e-4 =
            (1 cm)² for hand positions, (0.01 rad)² for angles). Not in Eq. 4: Σ estimated from
            4–14 demonstrations (PFT Sec. V-A) is otherwise near-singular.
        max_step: largest number of library steps the online alignment advances per frame (the
            test reach may be up to this many times faster than the library).
        align_iterations: 1 aligns every demonstration to the class medoid (PFT Sec. III: "full
            DTW ... to determine an optimal alignment among the demonstrations"); each extra
            iteration re-aligns them to the current mean (DTW barycentre averaging).
        min_reaches_per_class: fewer training reaches than this in a motion class is an error
            (Eq. 4 needs at least 2), unless ``small_classes='pool'``.
        small_classes: ``raise`` (default) or ``pool``: classes with 1 reach use the pooled
            average covariance of the others, classes with no reach are left out (probability
            0 unless every allowed class is missing, then uniform).
    """

    features: FeatureKind = "hand"
    reg_covar: float = 1e-4
    max_step: int = 2
    align_iterations: int = 1
    min_reaches_per_class: int = 2
    small_classes: SmallClasses = "raise"

    def __post_init__(self) -> None:
        check_feature_kind(self.features)
        check_small_classes(self.small_classes)
        if not self.reg_covar > 0:
            raise ValueError(f"reg_covar must be > 0, got {self.reg_covar}")
        if self.max_step < 1 or self.align_iterations < 1 or self.min_reaches_per_class < 2:
            raise ValueError(
                "max_step and align_iterations must be >= 1, min_reaches_per_class >= 2"
            )


def align_class(series: list[np.ndarray], iterations: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """Align one class's demonstrations with full DTW.

    Returns:
        reference: (L, d) the series they were last aligned to (medoid, or mean after extra
            iterations).
        aligned: (N, L, d) each demonstration warped onto the reference's time axis.
    """
    reference = series[medoid_index(series)]
    aligned = np.stack([align_to_reference(s, reference)[0] for s in series])
    for _ in range(iterations - 1):
        reference = aligned.mean(axis=0)
        aligned = np.stack([align_to_reference(s, reference)[0] for s in series])
    return reference, aligned


def gaussian_cost_coefficients(mu: np.ndarray, cov: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Coefficients A (C·L, d(d+1)/2 + d + 1) with ``A @ sym_quad_features(f)`` the Gaussian
    negative log-likelihood −log N(f; μ, Σ) at every step (+inf at padded steps).

    −log N = ½ Σ⁻¹:ffᵀ − (Σ⁻¹μ)·f + ½ μᵀΣ⁻¹μ + g, with g = ½ (d log 2π + log|Σ|) (Eq. 7's first
    term) and h = Σ⁻¹ (its second) precomputed here. Σ⁻¹ is symmetric, so ½ Σ⁻¹:ffᵀ takes
    the upper triangle of ffᵀ once: ½ h_ii on the diagonal, h_ij (both halves) above it.
    """
    c, ll, d = mu.shape
    eye = np.eye(d)
    cov = np.where(valid[..., None, None], cov, eye)
    chol = np.linalg.cholesky(cov)
    logdet = 2.0 * np.log(np.diagonal(chol, axis1=-2, axis2=-1)).sum(-1)
    prec = np.linalg.inv(cov)
    prec = 0.5 * (prec + np.swapaxes(prec, -1, -2))
    g = 0.5 * (d * np.log(2.0 * np.pi) + logdet)
    pm = np.einsum("clij,clj->cli", prec, mu)
    const = 0.5 * np.einsum("cli,cli->cl", mu, pm) + g
    const = np.where(valid, const, np.inf)
    iu = np.triu_indices(d)
    weight = np.where(iu[0] == iu[1], 0.5, 1.0)
    a = np.concatenate([weight * prec[..., iu[0], iu[1]], -pm, const[..., None]], axis=-1)
    a = a.reshape(c * ll, -1)
    a[~valid.reshape(-1), :-1] = 0.0
    return np.ascontiguousarray(a)


@functools.cache
def _upper(d: int) -> np.ndarray:
    """Flat indices of the upper triangle of a (d, d) matrix, row by row."""
    i, j = np.triu_indices(d)
    return i * d + j


def sym_quad_features(f: np.ndarray) -> np.ndarray:
    """[upper triangle of ffᵀ (row by row), f, 1]: what `gaussian_cost_coefficients` weighs."""
    return np.concatenate([np.outer(f, f).ravel()[_upper(f.shape[0])], f, [1.0]])


@register
class PFT(MotionClassPredictor):
    """Probabilistic flow tubes with online DTW (see the module docstring)."""

    name: ClassVar[str] = "pft"
    config_cls: ClassVar[type[PredictorConfig]] = PFTConfig
    config: PFTConfig
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {"tiny": {}}

    # -- library ------------------------------------------------------------------------------
    def _fit(self, dataset: ReachDataset) -> None:
        """Build the library of motions (Eqs. 3–4) from the training reaches."""
        cfg = self.config
        series, counts = self._training_series(dataset, cfg.min_reaches_per_class)
        n_classes = len(series)
        d = FEATURE_DIMS[cfg.features]
        refs: list[np.ndarray | None] = [None] * n_classes
        covs: list[np.ndarray | None] = [None] * n_classes
        for c in range(n_classes):
            if counts[c] == 0:
                continue
            if counts[c] == 1:
                refs[c] = series[c][0]
                continue
            _, aligned = align_class(series[c], cfg.align_iterations)
            ref = refs[c] = aligned.mean(axis=0)  # Eq. 4, mean
            dev = aligned - ref[None]
            covs[c] = np.einsum("nli,nlj->lij", dev, dev) / (counts[c] - 1)  # Eq. 4, Σ
        full = [cv for cv in covs if cv is not None]
        pooled = np.mean([cv.mean(axis=0) for cv in full], axis=0) if full else np.zeros((d, d))
        lengths = np.array([0 if r is None else len(r) for r in refs], dtype=np.int64)
        ll = int(lengths.max())
        mu = np.zeros((n_classes, ll, d))
        cov = np.tile(np.eye(d), (n_classes, ll, 1, 1))
        for c in range(n_classes):
            ref = refs[c]
            if ref is None:
                continue
            n = lengths[c]
            mu[c, :n] = ref
            cv = covs[c]
            if cv is None:
                cv = np.broadcast_to(pooled, (n, d, d))
            cov[c, :n] = cv + cfg.reg_covar * np.eye(d)
        self._set_library(mu, cov, lengths)

    def _set_library(self, mu: np.ndarray, cov: np.ndarray, lengths: np.ndarray) -> None:
        self._mu, self._cov, self._lengths = mu, cov, lengths
        self._n_classes, ll, _ = mu.shape
        valid = np.arange(ll)[None, :] < lengths[:, None]
        self._start_alignment(lengths)
        # the alignment's steps only (`OnlineDTW.valid`: one, +inf, for a class without
        # reaches), transposed: a row vector times a wide matrix is the faster product
        coef = gaussian_cost_coefficients(mu, cov, valid)[self._dtw.valid.reshape(-1)]
        self._coef_t = np.ascontiguousarray(coef.T)

    @property
    def library(self) -> dict[str, np.ndarray]:
        """The library: ``mu`` (C, L, d), ``cov`` (C, L, d, d) (ridge included), ``lengths``
        (C,) (0 for a class without reaches; steps past a class's length are padding)."""
        self._check_fitted()
        return {"mu": self._mu, "cov": self._cov, "lengths": self._lengths}

    def frame_costs(self, f: np.ndarray) -> np.ndarray:
        """(C, L) −log N(f; μ_t[k], Σ_t[k]) of a feature vector at every library step."""
        steps = self._dtw.valid
        out = np.full(steps.shape, np.inf)
        out[steps] = self._step_costs(f)
        return out

    def _step_costs(self, f: np.ndarray) -> np.ndarray:
        """The costs of `frame_costs` at the library's steps only, flat (`OnlineDTW.step`)."""
        return sym_quad_features(f) @ self._coef_t

    # -- state ----------------------------------------------------------------------------------
    def get_state(self) -> dict[str, Any]:
        return self.library

    def set_state(self, state: dict[str, Any]) -> None:
        self._set_library(
            np.asarray(state["mu"], dtype=np.float64),
            np.asarray(state["cov"], dtype=np.float64),
            np.asarray(state["lengths"], dtype=np.int64),
        )
