"""Re-tracking for MEDIRL (Mitra et al., Sec. III-C): an LSTM predicts the next hand position and
the prediction is fused with the tracker's measurement, frame by frame.

The paper adopts the re-tracking of Yu & Zhou (2021, its ref. [38]) with "an LSTM recurrent neural
network with linear encoder and decoders, with 3 LSTM layers of 500 units each". Our streaming
rule (one reading of "the trajectory predicted by the LSTM and that tracked by the camera were
combined"):

- the LSTM, fed the re-tracked path so far, predicts the next position ``p̂``;
- a dropout frame (NaN) is replaced by ``p̂``;
- a spike (measurement farther than ``spike_threshold_m`` from ``p̂``) is replaced by ``p̂``, at
  most ``max_rejections`` frames in a row, dropouts included (after that the tracker is trusted
  again, so a real fast motion cannot be rejected for ever, and a prediction that has drifted
  through a long dropout does not reject the measurements that follow it; measured in
  ``docs/results_medirl.md``);
- otherwise the output is the blend ``blend · z + (1 - blend) · p̂``.

The network predicts the *residual* of the next step against a linear least-squares
extrapolation of the last `base_window` re-tracked positions (`extrapolation_weights`; window 2
is constant-velocity extrapolation ``2 p_t - p_{t-1}``). The decoder starts at zero, so an
untrained model is that extrapolator. A longer window lowers the noise the base prediction
carries: for white measurement noise σ the one-step extrapolation has variance 5 σ² with 2
points and 1.1 σ² with 5 (``σ² (1/W + (1 - t̄)² / Σ (t - t̄)²)``), at the cost of lag under
acceleration, which the LSTM residual learns to correct. Training is
in torch; streaming runs the same weights in numpy (one LSTM step per frame, no torch overhead),
so a checkpoint holds plain arrays and reloads bit-exactly.

Also here: `offline_clean` (the smoothing of training reaches the LSTM learns from) and
`KinematicsWindow` (causal velocity/acceleration/jerk from the last few positions, O(1) per frame).

Units: metres, seconds; positions (x, y, z) in the world frame.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.ndimage import gaussian_filter1d, median_filter

from baselines.determinism import deterministic
from baselines.features import fill_gaps

#: scale of the input position relative to the reach's first re-tracked position (m)
POS_SCALE_M = 0.3
#: scale of a frame-to-frame displacement at 30 Hz (m)
STEP_SCALE_M = 0.03
#: scale of the predicted residual against constant-velocity extrapolation (m)
RESID_SCALE_M = 0.01


def offline_clean(
    hand: np.ndarray, *, spike_threshold_m: float = 0.05, sigma_frames: float = 1.0
) -> np.ndarray:
    """A smoothed copy of a whole recorded hand path (T, 3), for training only (non-causal).

    NaN rows are interpolated; a frame farther than `spike_threshold_m` from the 5-frame running
    median is replaced by the median (a Hampel-type filter); then a Gaussian of `sigma_frames`.
    """
    x = fill_gaps(hand, min_valid=1)
    if len(x) >= 5:
        med = median_filter(x, size=(5, 1), mode="nearest")
        bad = np.linalg.norm(x - med, axis=1) > spike_threshold_m
        x[bad] = med[bad]
    if sigma_frames > 0 and len(x) > 2:
        x = gaussian_filter1d(x, sigma_frames, axis=0, mode="nearest")
    return x


class KinematicsWindow:
    """Causal derivatives at the newest of the last `window` positions (uniform frames).

    A cubic is fitted by least squares to the window (times ``-(W-1)·dt … 0``); velocity,
    acceleration and jerk are its derivatives at 0. The fit is a fixed (4, W) matrix, so each
    `push` is O(W), independent of how many frames came before; the buffer never grows past W.
    """

    def __init__(self, window: int, dt_s: float) -> None:
        if window < 4:
            raise ValueError(f"window must be >= 4 frames for a cubic fit, got {window}")
        if not dt_s > 0:
            raise ValueError(f"dt_s must be > 0, got {dt_s}")
        self.window = int(window)
        tt = (np.arange(self.window) - (self.window - 1)) * float(dt_s)
        vander = np.vander(tt, 4, increasing=True)  # columns 1, t, t², t³
        self._fit = np.linalg.pinv(vander)  # (4, W): coefficients from positions
        self._buf: deque[np.ndarray] = deque(maxlen=self.window)

    def reset(self) -> None:
        self._buf.clear()

    def __len__(self) -> int:
        return len(self._buf)

    @property
    def full(self) -> bool:
        return len(self._buf) == self.window

    def push(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """Add position `p` (d,); once the window is full return (velocity m/s, acceleration
        m/s², jerk m/s³) at `p`, else None."""
        self._buf.append(np.asarray(p, dtype=np.float64))
        if not self.full:
            return None
        coef = self._fit @ np.asarray(self._buf)  # (4, d)
        return coef[1], 2.0 * coef[2], 6.0 * coef[3]


def path_kinematics(
    path: np.ndarray, window: int, dt_s: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`KinematicsWindow` run along a path (T, d): (valid mask (T,), velocity, acceleration,
    jerk), each (T, d) with zeros where the window was not yet full."""
    kw = KinematicsWindow(window, dt_s)
    t, d = path.shape
    ok = np.zeros(t, dtype=bool)
    out = np.zeros((3, t, d))
    for i in range(t):
        r = kw.push(path[i])
        if r is not None:
            ok[i] = True
            out[:, i] = r
    return ok, out[0], out[1], out[2]


# -- the LSTM -------------------------------------------------------------------------------


def extrapolation_weights(window: int) -> np.ndarray:
    """(W,) weights ``w`` with ``p̂_{t+1} = Σ_k w_k p_{t-W+1+k}``: the straight line fitted by
    least squares to the last `window` positions (oldest first), evaluated one frame ahead."""
    if window < 2:
        raise ValueError(f"window must be >= 2 frames for a linear fit, got {window}")
    tt = np.arange(window, dtype=np.float64) - (window - 1)
    fit = np.linalg.pinv(np.column_stack([np.ones(window), tt]))  # (2, W)
    return fit[0] + fit[1]  # value at t = +1


def lstm_inputs(p: np.ndarray, p_prev: np.ndarray, p_start: np.ndarray) -> np.ndarray:
    """Network input (6,) for the current position `p`: position from the reach's start and the
    last displacement, both scaled."""
    return np.concatenate([(p - p_start) / POS_SCALE_M, (p - p_prev) / STEP_SCALE_M])


def build_lstm_net(hidden: int, layers: int, encoder: int) -> Any:
    """The torch network: linear encoder 6 → `encoder`, LSTM (`layers` × `hidden`), linear
    decoder → 3 (zero-initialised, so the untrained net predicts constant velocity)."""
    import torch
    from torch import nn

    class LstmNet(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.enc = nn.Linear(6, encoder)
            self.lstm = nn.LSTM(encoder, hidden, num_layers=layers, batch_first=True)
            self.dec = nn.Linear(hidden, 3)
            nn.init.zeros_(self.dec.weight)
            nn.init.zeros_(self.dec.bias)

        def forward(self, x: torch.Tensor) -> torch.Tensor:
            out, _ = self.lstm(self.enc(x))
            return self.dec(out)

    return LstmNet()


def lstm_weights(net: Any) -> dict[str, np.ndarray]:
    """The network's parameters as float64 numpy arrays (names of the torch state dict)."""
    return {k: v.detach().cpu().numpy().astype(np.float64) for k, v in net.state_dict().items()}


@deterministic()
def train_lstm(
    paths: Sequence[np.ndarray],
    *,
    hidden: int,
    layers: int,
    encoder: int,
    epochs: int,
    lr: float,
    noise_m: float,
    seed: int,
    progress: bool = False,
    base_window: int = 2,
) -> tuple[dict[str, np.ndarray], list[float]]:
    """Train the one-step predictor on clean paths (each (T, 3), T >= 3).

    Inputs are the paths plus white noise of `noise_m` (so the net learns to predict from a
    noisy past, as when it re-tracks); the target is the clean next position. Full-batch Adam on
    the padded, masked batch; the residual is against `extrapolation_weights(base_window)` of
    the noisy inputs (the first position repeated before the start, as `Retracker` does).
    Returns (numpy weights, loss per epoch in m²).
    """
    import torch

    paths = [np.asarray(p, dtype=np.float64) for p in paths if len(p) >= 3]
    if not paths:
        raise ValueError("train_lstm needs at least one path of >= 3 frames")
    wts = extrapolation_weights(base_window)
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    net = build_lstm_net(hidden, layers, encoder)
    opt = torch.optim.Adam(net.parameters(), lr=lr)
    n, tmax = len(paths), max(len(p) for p in paths) - 1
    clean = np.zeros((n, tmax + 1, 3))
    mask = np.zeros((n, tmax))
    for i, p in enumerate(paths):
        clean[i, : len(p)] = p
        clean[i, len(p) :] = p[-1]
        mask[i, : len(p) - 1] = 1.0
    target = torch.from_numpy(clean[:, 1:].astype(np.float32))
    mask_t = torch.from_numpy(mask.astype(np.float32))
    losses: list[float] = []
    it: Any = range(epochs)
    if progress:
        from tqdm.auto import tqdm

        it = tqdm(it, desc="re-tracking LSTM", leave=False)
    for _ in it:
        noisy = clean + rng.normal(0.0, noise_m, size=clean.shape)
        cur = noisy[:, :-1]
        prev = np.concatenate([noisy[:, :1], noisy[:, :-2]], axis=1)
        x = np.concatenate(
            [(cur - noisy[:, :1]) / POS_SCALE_M, (cur - prev) / STEP_SCALE_M], axis=2
        )
        padded = np.concatenate([np.repeat(noisy[:, :1], base_window - 1, axis=1), cur], axis=1)
        base = np.asarray(sum(w * padded[:, k : k + tmax] for k, w in enumerate(wts)))
        resid = net(torch.from_numpy(x.astype(np.float32)))
        pred = torch.from_numpy(base.astype(np.float32)) + RESID_SCALE_M * resid
        err = ((pred - target) ** 2).sum(-1)
        loss = (err * mask_t).sum() / mask_t.sum()
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    return lstm_weights(net), losses


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


class NumpyLstm:
    """The trained network, one step at a time, in numpy (same maths as ``torch.nn.LSTM``:
    gates i, f, g, o)."""

    def __init__(self, weights: dict[str, np.ndarray]) -> None:
        self.layers = 0
        while f"lstm.weight_ih_l{self.layers}" in weights:
            self.layers += 1
        if self.layers == 0:
            raise ValueError("LSTM weights have no layer 'lstm.weight_ih_l0'")
        self.w = {k: np.asarray(v, dtype=np.float64) for k, v in weights.items()}
        self.hidden = self.w["lstm.weight_hh_l0"].shape[1]
        self.reset()

    def reset(self) -> None:
        self.h = np.zeros((self.layers, self.hidden))
        self.c = np.zeros((self.layers, self.hidden))

    def step(self, x: np.ndarray) -> np.ndarray:
        """One input (6,) → the decoder output (3,); the state advances."""
        w = self.w
        u = w["enc.weight"] @ x + w["enc.bias"]
        hs = self.hidden
        for k in range(self.layers):
            g = (
                w[f"lstm.weight_ih_l{k}"] @ u
                + w[f"lstm.bias_ih_l{k}"]
                + w[f"lstm.weight_hh_l{k}"] @ self.h[k]
                + w[f"lstm.bias_hh_l{k}"]
            )
            i, f = _sigmoid(g[:hs]), _sigmoid(g[hs : 2 * hs])
            gg, o = np.tanh(g[2 * hs : 3 * hs]), _sigmoid(g[3 * hs :])
            self.c[k] = f * self.c[k] + i * gg
            self.h[k] = o * np.tanh(self.c[k])
            u = self.h[k]
        return w["dec.weight"] @ u + w["dec.bias"]


class Retracker:
    """Streaming re-tracking (see the module docstring): `step(z)` takes one measurement (3,)
    (NaN for a dropout) and returns the re-tracked position (3,), or None before the first
    finite measurement. With ``enabled=False`` measurements pass through unchanged (NaN stays
    NaN). O(1) per frame: the state is the LSTM state and the last `base_window` positions.
    """

    def __init__(
        self,
        weights: dict[str, np.ndarray],
        *,
        blend: float = 0.5,
        spike_threshold_m: float = 0.08,
        max_rejections: int = 3,
        enabled: bool = True,
        base_window: int = 2,
    ) -> None:
        if not 0.0 < blend <= 1.0:
            raise ValueError(f"blend must be in (0, 1], got {blend}")
        if not spike_threshold_m > 0:
            raise ValueError(f"spike_threshold_m must be > 0, got {spike_threshold_m}")
        if max_rejections < 0:
            raise ValueError(f"max_rejections must be >= 0, got {max_rejections}")
        self.net = NumpyLstm(weights)
        self._wts = extrapolation_weights(base_window)
        self._hist: deque[np.ndarray] = deque(maxlen=int(base_window))
        self.blend = float(blend)
        self.spike_threshold_m = float(spike_threshold_m)
        self.max_rejections = int(max_rejections)
        self.enabled = bool(enabled)
        self.reset()

    def reset(self) -> None:
        self.net.reset()
        self._hist.clear()
        self.p: np.ndarray | None = None
        self.p_prev: np.ndarray | None = None
        self.p_start: np.ndarray | None = None
        self.pred_next: np.ndarray | None = None
        self.n_rejected = 0
        #: what happened to the last frame: "start", "pass", "blend", "dropout", "spike", "none"
        self.last_action = "none"

    def _advance(self, p: np.ndarray) -> None:
        assert self.p_start is not None
        prev = p if self.p is None else self.p
        resid = self.net.step(lstm_inputs(p, prev, self.p_start))
        if not self._hist:  # the start repeated, as in training
            self._hist.extend([p] * (self._hist.maxlen or 1))
        else:
            self._hist.append(p)
        base = sum(w * q for w, q in zip(self._wts, self._hist, strict=True))
        self.pred_next = base + RESID_SCALE_M * resid
        self.p_prev, self.p = prev, p

    def step(self, z: np.ndarray) -> np.ndarray | None:
        z = np.asarray(z, dtype=np.float64)
        finite = bool(np.all(np.isfinite(z)))
        if not self.enabled:
            self.last_action = "pass"
            return z.copy()
        if self.p is None:
            if not finite:
                self.last_action = "none"
                return None
            self.p_start = z.copy()
            self._advance(z.copy())
            self.last_action = "start"
            return z.copy()
        assert self.pred_next is not None
        pred = self.pred_next
        if not finite:
            p, self.last_action = pred.copy(), "dropout"
            self.n_rejected += 1
        elif (
            np.linalg.norm(z - pred) > self.spike_threshold_m
            and self.n_rejected < self.max_rejections
        ):
            p, self.last_action = pred.copy(), "spike"
            self.n_rejected += 1
        else:
            p = self.blend * z + (1.0 - self.blend) * pred
            self.last_action = "blend"
            self.n_rejected = 0
        self._advance(p)
        return p

    def run(self, hand: np.ndarray) -> np.ndarray:
        """Re-track a whole path (T, 3) from a fresh state; rows before the first finite
        measurement stay NaN."""
        self.reset()
        out = np.full((len(hand), 3), np.nan)
        for i, z in enumerate(np.asarray(hand, dtype=np.float64)):
            p = self.step(z)
            if p is not None:
                out[i] = p
        return out
