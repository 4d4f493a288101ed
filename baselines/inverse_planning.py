r"""Bayesian goal inference by inverse planning with a minimum-jerk cost (``inverse_planning``).

The posterior over targets follows Dragan & Srinivasa's legibility formulation ("Generating
legible motion", RSS 2013, Eq. 3–4): a person moving from $S$ to $Q$ toward goal $g$ is assumed
to be (Boltzmann-)rational in a cost $C$,

$$P(g \mid \xi_{S\to Q}) \propto P(g)\,
  \frac{\exp\big(-\beta\,[C(\xi_{S\to Q}) + V_g(Q)]\big)}{\exp\big(-\beta\,V_g(S)\big)},$$

where $V_g(x)$ is the cost of the best continuation from $x$ to $g$. The cost
$C(\xi_{S\to Q})$ of the path already travelled is the same for every goal and cancels in the
normalisation, so the log-posterior is $\log P(g) - \beta\,(V_g(Q) - V_g(S))$.

Here the cost is grounded in human reaching: the integrated squared jerk of the hand plus a
price $\rho$ per second of movement (minimum-jerk reaching, Flash & Hogan 1985; the time price
makes the duration free, so fast and slow people are judged alike). $V_g(Q)$ is the cost of
the best minimum-jerk continuation from the hand's current *state* (position, velocity and
acceleration) to rest at $g$, minimised over the remaining time $T$:

$$V_g(Q) = \min_T \sum_{a} w_a \int_0^T \dddot{x}_a(t)^2\,dt + \rho\,T,$$

with the closed-form quintic that joins (p, v, a) to (g, 0, 0) in time T. A hand that moves fast
past a near target is expensive to stop there, and a hand already moving toward g is cheap to
bring to rest at g: the velocity carries the intent, not only the path length. The vertical
axis has its own weight w_z (a lift over the table is common to every target).

The hand state comes from a Kalman filter (constant acceleration, white jerk, variable frame
interval, dropouts predicted through) rather than raw differences of noisy frames. Its
measurement noise is estimated from the training reaches (the residual of a Savitzky–Golay
smooth) and its process noise chosen by the filter's innovation likelihood; β, ρ and w_z are
fitted by maximum likelihood of the true targets over the training frames (the rationality of
Dragan & Srinivasa's model, and its calibration). The task prior enters as P(g).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
from scipy.optimize import minimize
from scipy.signal import savgol_filter

from baselines.base import Belief, Frame, Predictor, PredictorConfig, normalize_log
from baselines.registry import register
from human_models import ReachDataset

CostName = Literal["min_jerk", "path_length"]
FilterName = Literal["kalman", "raw"]


# The minimum-jerk quintic from (p, v, a) to (g, 0, 0) in time T has, with d = g − p,
#   c3 T³ = (20d − 12vT − 3aT²)/2,  c4 T⁴ = (−30d + 16vT + 3aT²)/2,  c5 T⁵ = (12d − 6vT − aT²)/2,
# and ∫_0^T (6c3 + 24c4 t + 60c5 t²)² dt = [36A² + 144AB + 192B² + 240AC + 720BC + 720C²] / T⁵
# with (A, B, C) = (c3T³, c4T⁴, c5T⁵): a quadratic form in x = (d, vT, aT²) over T⁵,
# J = xᵀ Q x / T⁵, Q = Lᵀ P L. It splits into six terms, each a product of the state and goal
# (d², dv, da, v², va, a²) and a power of T, so the cost over a grid of T is one matrix product.
_L = np.array([[10.0, -6.0, -1.5], [-15.0, 8.0, 1.5], [6.0, -3.0, -0.5]])
_P = np.array([[36.0, 72.0, 120.0], [72.0, 192.0, 360.0], [120.0, 360.0, 720.0]])
_Q = _L.T @ _P @ _L
#: the coefficient of each term (d², dv, da, v², va, a²) and the power of T it is divided by
_TERM_COEF = np.array([_Q[0, 0], 2 * _Q[0, 1], 2 * _Q[0, 2], _Q[1, 1], 2 * _Q[1, 2], _Q[2, 2]])
_TERM_POWER = np.array([5.0, 4.0, 3.0, 3.0, 2.0, 1.0])


def jerk_terms(state: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """(..., K, 6, 3) per-axis terms of the jerk cost from every state (..., 3, 3) (per axis:
    position m, velocity m/s, acceleration m/s²) to rest at each goal (K, 3): the products
    (d², dv, da, v², va, a²) times their coefficient; `cheapest` adds the powers of T."""
    p, v, a = state[..., None, :, 0], state[..., None, :, 1], state[..., None, :, 2]
    d = goals - p  # (..., K, 3)
    v, a = np.broadcast_to(v, d.shape), np.broadcast_to(a, d.shape)
    terms = np.stack([d * d, d * v, d * a, v * v, v * a, a * a], axis=-2)
    return terms * _TERM_COEF[:, None]


def cheapest(terms: np.ndarray, T_grid: np.ndarray, rho: float, w: np.ndarray) -> np.ndarray:
    """(..., K) V_g = min over T in `T_grid` (s) of Σ_axes w_a J_a(T) + ρ·T, from `jerk_terms`
    (..., K, 6, 3); ρ in m²/s⁶, `w` (3,) the axes' weights."""
    powers = T_grid[None, :] ** -_TERM_POWER[:, None]  # (6, G)
    lead = terms.shape[:-2]
    weighted = terms.reshape(-1, 3) @ w  # 2-D products: BLAS, not a stack of tiny ones
    total = weighted.reshape(-1, 6) @ powers + rho * T_grid
    return total.min(axis=-1).reshape(lead)


class HandFilter:
    """Constant-acceleration Kalman filter of the hand, one shared covariance for the three
    axes (they have the same model and noise), white jerk of spectral density `q` (m²/s⁵)
    and measurement noise `r` (m, standard deviation)."""

    def __init__(self, q: float, r: float) -> None:
        self.q = float(q)
        self.r2 = float(r) ** 2
        self.x: np.ndarray | None = None  # (3 axes, 3): position, velocity, acceleration
        self.P = np.zeros((3, 3))
        self.t = 0.0
        #: negative log-likelihood of the innovations so far (the filter's fit to the data)
        self.nll = 0.0

    def step(self, t: float, z: np.ndarray) -> np.ndarray | None:
        """Take the frame at time `t` (s) with position `z` (3,) (NaN: dropout); returns the
        filtered state (3, 3), or None before the first valid frame."""
        finite = bool(np.all(np.isfinite(z)))
        if self.x is None:
            if not finite:
                return None
            self.x = np.zeros((3, 3))
            self.x[:, 0] = z
            self.P = np.diag([self.r2, 0.05, 5.0])  # at rest within ~0.2 m/s, ~2 m/s²
            self.t = t
            return self.x
        dt = max(t - self.t, 1e-6)
        self.t = t
        F = np.array([[1.0, dt, 0.5 * dt**2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        Q = self.q * np.array(
            [
                [dt**5 / 20, dt**4 / 8, dt**3 / 6],
                [dt**4 / 8, dt**3 / 3, dt**2 / 2],
                [dt**3 / 6, dt**2 / 2, dt],
            ]
        )
        self.x = self.x @ F.T
        self.P = F @ self.P @ F.T + Q
        if finite:
            s = self.P[0, 0] + self.r2
            e = z - self.x[:, 0]
            self.nll += 0.5 * float(e @ e / s + 3.0 * np.log(2.0 * np.pi * s))
            k = self.P[:, 0] / s
            self.x = self.x + np.outer(e, k)
            self.P = self.P - np.outer(k, self.P[0, :])
        return self.x


def _raw_state(hist_t: list[float], hist_p: list[np.ndarray]) -> np.ndarray:
    """(3, 3) state from the last three valid frames by finite differences (the ablation of
    the filter)."""
    x = np.zeros((3, 3))
    x[:, 0] = hist_p[-1]
    if len(hist_p) >= 2:
        x[:, 1] = (hist_p[-1] - hist_p[-2]) / max(hist_t[-1] - hist_t[-2], 1e-6)
    if len(hist_p) >= 3:
        v0 = (hist_p[-2] - hist_p[-3]) / max(hist_t[-2] - hist_t[-3], 1e-6)
        x[:, 2] = (x[:, 1] - v0) / max(hist_t[-1] - hist_t[-2], 1e-6)
    return x


class _Tracker:
    """The hand state of one reach: the Kalman filter, or finite differences of raw frames."""

    def __init__(self, kind: FilterName, q: float, r: float) -> None:
        self.kalman = HandFilter(q, r) if kind == "kalman" else None
        self.hist_t: list[float] = []
        self.hist_p: list[np.ndarray] = []

    def step(self, t: float, z: np.ndarray) -> np.ndarray | None:
        """The (3, 3) state after the frame (t s, z m), or None before a valid frame."""
        if self.kalman is not None:
            x = self.kalman.step(t, z)
            return None if x is None else x.copy()
        if not np.all(np.isfinite(z)):
            return None if not self.hist_p else _raw_state(self.hist_t, self.hist_p)
        self.hist_t = [*self.hist_t[-2:], t]
        self.hist_p = [*self.hist_p[-2:], np.asarray(z, dtype=np.float64)]
        return _raw_state(self.hist_t, self.hist_p)


def track(traj_t: np.ndarray, hand: np.ndarray, kind: FilterName, q: float, r: float) -> np.ndarray:
    """(T, 3, 3) hand states of a whole reach (NaN rows before its first valid frame)."""
    tracker = _Tracker(kind, q, r)
    out = np.full((len(traj_t), 3, 3), np.nan)
    for i, (t, z) in enumerate(zip(traj_t, hand, strict=True)):
        x = tracker.step(float(t), z)
        if x is not None:
            out[i] = x
    return out


def measurement_noise_m(dataset: ReachDataset) -> float:
    """Sensor noise (m, standard deviation per axis) of `dataset`: the robust spread (MAD) of
    the residual of a 7-frame quadratic Savitzky–Golay smooth, corrected for the part of the
    noise the smooth keeps (a 7-point quadratic fit passes ~52 % of white noise's variance)."""
    res = []
    for traj in dataset:
        h = traj.hand[np.all(np.isfinite(traj.hand), axis=1)]
        if len(h) >= 9:
            res.append((h - savgol_filter(h, 7, 2, axis=0)).ravel())
    if not res:
        return 0.005
    r = np.concatenate(res)
    sigma = 1.4826 * float(np.median(np.abs(r - np.median(r))))
    return max(sigma / np.sqrt(1.0 - 0.524), 5e-4)


def process_noise(
    dataset: ReachDataset, r: float, candidates: np.ndarray, n_reaches: int = 40, seed: int = 0
) -> float:
    """The white-jerk density q (m²/s⁵) among `candidates` that maximises the filter's
    innovation likelihood on up to `n_reaches` training reaches."""
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(dataset), size=min(n_reaches, len(dataset)), replace=False)
    scores = []
    for q in candidates:
        nll = 0.0
        for i in pick:
            f = HandFilter(float(q), r)
            traj = dataset[int(i)]
            for t, z in zip(traj.t, traj.hand, strict=True):
                f.step(float(t), z)
            nll += f.nll
        scores.append(nll)
    return float(candidates[int(np.argmin(scores))])


@dataclass(frozen=True)
class InversePlanningConfig(PredictorConfig):
    """Options of `InversePlanning`.

    Attributes:
        cost: ``"min_jerk"`` (the state's jerk-optimal continuation, the default) or
            ``"path_length"`` (V_g = distance to g: Dragan & Srinivasa's simplest cost, which
            ignores the velocity; kept for the ablation).
        filter: ``"kalman"`` (the default) or ``"raw"`` (finite differences; ablation).
        fit_params: fit β, ρ and w_z on the training reaches; False uses the values below.
        beta: rationality β (1/(m²/s⁵)) when not fitted.
        rho: price of one second of movement (m²/s⁶) when not fitted.
        w_z: weight of the vertical jerk when not fitted (horizontal axes weigh 1).
        horizon_min_s, horizon_max_s, n_horizons: the grid of remaining times T (s,
            geometric) over which the cost-to-go is minimised.
        frames_per_reach: training frames per reach used to fit (evenly over the reach).
        max_fit_cells: at most this many frame × target cells in the fit (frames are
            sub-sampled for large K).
        seed: seed of the sub-sampling.
    """

    cost: CostName = "min_jerk"
    filter: FilterName = "kalman"
    fit_params: bool = True
    beta: float = 0.01
    rho: float = 500.0
    w_z: float = 0.5
    horizon_min_s: float = 0.02
    horizon_max_s: float = 4.0
    n_horizons: int = 40
    frames_per_reach: int = 12
    max_fit_cells: int = 60_000
    seed: int = 0

    def __post_init__(self) -> None:
        if self.cost not in ("min_jerk", "path_length"):
            raise ValueError(f"cost must be 'min_jerk' or 'path_length', got {self.cost!r}")
        if self.filter not in ("kalman", "raw"):
            raise ValueError(f"filter must be 'kalman' or 'raw', got {self.filter!r}")
        if self.beta <= 0 or self.rho <= 0 or not 0.0 <= self.w_z <= 1.0:
            raise ValueError("beta and rho must be > 0 and w_z in [0, 1]")
        if not 0 < self.horizon_min_s < self.horizon_max_s or self.n_horizons < 2:
            raise ValueError("need 0 < horizon_min_s < horizon_max_s and n_horizons >= 2")
        if self.frames_per_reach < 1 or self.max_fit_cells < 100:
            raise ValueError("frames_per_reach must be >= 1 and max_fit_cells >= 100")


@dataclass(frozen=True)
class _Params:
    """The fitted model: rationality β, time price ρ, vertical weight w_z, filter noises."""

    beta: float
    rho: float
    w_z: float
    q: float
    r: float


def _grid(cfg: InversePlanningConfig) -> np.ndarray:
    """The remaining times T (s) over which the cost-to-go is minimised."""
    return np.geomspace(cfg.horizon_min_s, cfg.horizon_max_s, cfg.n_horizons)


def costs(cfg: InversePlanningConfig, states: np.ndarray, goals: np.ndarray) -> np.ndarray:
    """What `values` needs of the states (..., 3, 3) that the parameters do not change:
    `jerk_terms` (..., K, 6, 3) for the minimum-jerk cost, the squared per-axis distances
    (..., K, 3) for the path length."""
    if cfg.cost == "path_length":
        return (states[..., None, :, 0] - goals) ** 2
    return jerk_terms(states, goals)


def values(cfg: InversePlanningConfig, prm: _Params, c: np.ndarray) -> np.ndarray:
    """(..., K) cost-to-go V_g from `costs` under the parameters `prm`."""
    w = np.array([1.0, 1.0, prm.w_z])
    if cfg.cost == "path_length":
        return np.sqrt(c @ w)
    return cheapest(c, _grid(cfg), prm.rho, w)


def log_posterior(
    prm: _Params, v_now: np.ndarray, v_start: np.ndarray, log_prior: np.ndarray | None = None
) -> np.ndarray:
    """(..., K) unnormalised log P(g | ξ_{S→Q}) = log P(g) − β (V_g(Q) − V_g(S))."""
    out = -prm.beta * (v_now - v_start)
    return out if log_prior is None else out + log_prior


def _rest(p: np.ndarray) -> np.ndarray:
    """(..., 3, 3) states at rest at positions `p` (..., 3)."""
    s = np.zeros((*p.shape[:-1], 3, 3))
    s[..., 0] = p
    return s


def _training_frames(
    cfg: InversePlanningConfig, dataset: ReachDataset, q: float, r: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(states (N, 3, 3), starts (N, 3), labels (N,)) of frames spread evenly over every
    training reach, sub-sampled to at most ``max_fit_cells / K`` frames."""
    fracs = np.linspace(0.05, 0.95, cfg.frames_per_reach)
    states, starts, labels = [], [], []
    for traj in dataset:
        x = track(traj.t, traj.hand, cfg.filter, q, r)
        ok = np.flatnonzero(np.isfinite(x[:, 0, 0]))
        if len(ok) < 2:
            continue
        at = np.searchsorted(traj.t, traj.t[0] + fracs * traj.duration_s).clip(ok[0], len(x) - 1)
        at = at[np.isfinite(x[at, 0, 0])]
        states.append(x[at])
        starts.append(np.repeat(x[ok[0], :, 0][None], len(at), axis=0))
        labels.append(np.full(len(at), traj.target))
    if not states:
        raise ValueError("inverse_planning: no training reach has two valid frames; fit on reaches")
    s, p, y = np.concatenate(states), np.concatenate(starts), np.concatenate(labels)
    cap = max(cfg.max_fit_cells // dataset.layout.n_targets, 50)
    if len(y) > cap:
        keep = np.random.default_rng(cfg.seed).choice(len(y), size=cap, replace=False)
        s, p, y = s[keep], p[keep], y[keep]
    return s, p, y


def _rest_to_rest_rho(t: np.ndarray, hand: np.ndarray) -> float:
    """ρ (m²/s⁶) at which a rest-to-rest minimum-jerk reach over this reach's distance D takes
    its duration T: the optimum of 720 D²/T⁵ + ρT is at ρ = 3600 D²/T⁶ (NaN without frames)."""
    ok = np.flatnonzero(np.all(np.isfinite(hand), axis=1))
    if len(ok) < 2:
        return float("nan")
    dist = float(np.linalg.norm(hand[ok[-1]] - hand[ok[0]]))
    return 3600.0 * dist**2 / max(float(t[ok[-1]] - t[ok[0]]), 0.1) ** 6


def fit_params(cfg: InversePlanningConfig, dataset: ReachDataset) -> _Params:
    """Maximum-likelihood β, ρ, w_z on the training reaches, after the filter's noises."""
    r = measurement_noise_m(dataset)
    q = process_noise(dataset, r, np.geomspace(1.0, 1e4, 9), seed=cfg.seed)
    base = _Params(cfg.beta, cfg.rho, cfg.w_z, q, r)
    if not cfg.fit_params:
        return base
    states, starts, y = _training_frames(cfg, dataset, q, r)
    goals = dataset.layout.targets
    # ρ from the reaches' own timing: the rest-to-rest optimum T* = (3600 D²/ρ)^{1/6}
    rho0 = float(np.nanmedian([_rest_to_rest_rho(t.t, t.hand) for t in dataset]))

    def unpack(th: np.ndarray) -> _Params:
        return _Params(
            float(np.exp(th[0])), float(np.exp(th[1])), float(1.0 / (1.0 + np.exp(-th[2]))), q, r
        )

    c_now, c_start = costs(cfg, states, goals), costs(cfg, _rest(starts), goals)

    def nll(th: np.ndarray) -> float:
        prm = unpack(th)
        lp = log_posterior(prm, values(cfg, prm, c_now), values(cfg, prm, c_start))
        m = lp.max(axis=1, keepdims=True)
        lse = m[:, 0] + np.log(np.exp(lp - m).sum(axis=1))
        return float(np.mean(lse - lp[np.arange(len(y)), y]))

    th0 = np.array([0.0, np.log(max(rho0, 1e-3)), 0.0])
    scale = np.median(np.abs(values(cfg, unpack(th0), c_start)))
    th0[0] = np.log(2.0 / max(float(scale), 1e-9))
    simplex = th0 + np.vstack([np.zeros(3), np.eye(3)])  # steps of e (β, ρ) and ~0.25 (w_z)
    res = minimize(
        nll,
        th0,
        method="Nelder-Mead",
        options={"maxiter": 150, "xatol": 1e-2, "fatol": 1e-4, "initial_simplex": simplex},
    )
    return unpack(res.x)


@register
class InversePlanning(Predictor):
    """Goal inference by inverse planning with a minimum-jerk cost (module docstring)."""

    name: ClassVar[str] = "inverse_planning"
    config_cls: ClassVar[type[PredictorConfig]] = InversePlanningConfig
    config: InversePlanningConfig
    presets: ClassVar[Mapping[str, Mapping[str, Any]]] = {
        # the model is as small at every size; tiny only fits on fewer frames
        "tiny": {"max_fit_cells": 20_000}
    }

    def _fit(self, dataset: ReachDataset) -> None:
        self.params = fit_params(self.config, dataset)

    def _reset(self) -> None:
        self._tracker = _Tracker(self.config.filter, self.params.q, self.params.r)
        self._v_start: np.ndarray | None = None
        with np.errstate(divide="ignore"):
            self._log_prior = None if self._prior is None else np.log(self._prior)
        k = self.n_targets
        self._belief = Belief(np.full(k, 1.0 / k) if self._prior is None else self._prior.copy())

    def _update(self, frame: Frame) -> Belief:
        x = self._tracker.step(float(frame.t), np.asarray(frame.hand, dtype=np.float64))
        if x is None:
            return self._belief
        goals = self.current_layout.targets
        cfg, prm = self.config, self.params
        if self._v_start is None:
            self._v_start = values(cfg, prm, costs(cfg, _rest(x[:, 0]), goals))
        lp = log_posterior(
            prm, values(cfg, prm, costs(cfg, x, goals)), self._v_start, self._log_prior
        )
        self._belief = Belief(normalize_log(lp))
        return self._belief

    def get_state(self) -> dict[str, Any]:
        p = self.params
        return {"beta": p.beta, "rho": p.rho, "w_z": p.w_z, "q": p.q, "r": p.r}

    def set_state(self, state: dict[str, Any]) -> None:
        self.params = _Params(
            *(float(np.asarray(state[k])) for k in ("beta", "rho", "w_z", "q", "r"))
        )
