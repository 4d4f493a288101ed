"""Sensor models: what a motion tracker makes of a true reach.

A `SensorPreset` describes a tracker by its rate and its error model; `apply_sensor` turns a clean
`ReachTrajectory` (e.g. a synthesized one) into what that tracker would have recorded:

1. `resample` onto the sensor's uniform clock (cubic spline; ``latency_s`` delays the signal);
2. per point (the hand and each of the 13 joints, independently, same model): white Gaussian noise
   (``noise_std_m`` per axis), a slow drift (first-order Gauss–Markov / Ornstein–Uhlenbeck process
   with stationary std ``drift_std_m`` and time constant ``drift_tau_s``) and outlier frames
   (probability ``spike_rate`` per frame, offset N(0, ``spike_std_m``²) per axis);
3. dropout bursts: a frame starts a burst with probability ``dropout_rate``; burst lengths are
   geometric with mean ``dropout_mean_frames``; a dropped frame is a whole NaN row in ``hand``,
   ``joints`` and ``arm_angles``.

``arm_angles`` are not recomputed from the noisy points: they stay the true angles plus white noise
of std ``√2 · noise_std_m / 0.30 m`` rad (the angle error of a 30 cm limb segment whose two end
points carry independent position noise), plus the dropouts.

Units: metres, seconds, radians. No PyBullet, no torch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from scipy.interpolate import CubicSpline
from scipy.signal import lfilter

from human_models.data import ReachTrajectory
from human_models.names import lookup

Interpolation = Literal["cubic", "linear"]
INTERPOLATIONS: tuple[str, ...] = ("cubic", "linear")

#: Limb segment length used to turn position noise into arm-angle noise (forearm / upper arm of an
#: adult are ~0.25–0.33 m).
_SEGMENT_M = 0.30


@dataclass(frozen=True)
class SensorPreset:
    """A tracker's rate and error model (metres, seconds).

    Attributes:
        name: preset name (a key of `SENSORS` for the built-in ones).
        rate_hz: output rate in Hz; ``0`` keeps the input's timestamps (no resampling).
        noise_std_m: white Gaussian position noise, std per axis, metres.
        drift_std_m: stationary std of the slow correlated error per axis, metres.
        dropout_rate: probability that a frame starts a dropout burst.
        dropout_mean_frames: mean burst length in frames (geometric, >= 1).
        spike_rate: probability that a point is an outlier in a frame.
        spike_std_m: outlier offset std per axis, metres.
        latency_s: delay between the motion and its report, seconds (frame at t shows t - latency).
        description: where the numbers come from.
        drift_tau_s: time constant of the drift process, seconds.
    """

    name: str
    rate_hz: float
    noise_std_m: float
    drift_std_m: float
    dropout_rate: float
    dropout_mean_frames: float
    spike_rate: float
    spike_std_m: float
    latency_s: float = 0.0
    description: str = ""
    drift_tau_s: float = 1.0

    def __post_init__(self) -> None:
        for f in ("rate_hz", "noise_std_m", "drift_std_m", "spike_std_m", "latency_s"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"SensorPreset.{f} must be a finite number >= 0, got {v!r}")
        for f in ("dropout_rate", "spike_rate"):
            v = getattr(self, f)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"SensorPreset.{f} must be a probability in [0, 1), got {v!r}")
        if not self.dropout_mean_frames >= 1.0:
            raise ValueError(
                f"SensorPreset.dropout_mean_frames must be >= 1, got {self.dropout_mean_frames!r}"
            )
        if not self.drift_tau_s > 0:
            raise ValueError(f"SensorPreset.drift_tau_s must be > 0, got {self.drift_tau_s!r}")

    @property
    def is_ideal(self) -> bool:
        """True when the preset adds no error at all (output = resampled truth)."""
        return (
            self.noise_std_m == 0
            and self.drift_std_m == 0
            and self.dropout_rate == 0
            and self.spike_rate == 0
            and self.latency_s == 0
        )


# The built-in trackers of the source papers, and where their numbers come from:
# - vicon120: PFT (Pérez-D'Arpino & Shah 2015, Sec. VI): "the Vicon motion capture system
#   (120Hz)". Optical marker capture is sub-millimetre: Merriaux et al. 2017 ("A study of Vicon
#   system positioning performance", Sensors 17(7)) measure ~0.15 mm static and < 2 mm dynamic
#   error; 0.5 mm white noise per axis. Markers hidden by the arm are gap-filled by the Vicon
#   pipeline, so no dropouts or outliers.
# - kinect30: FST-Trans (Sec. 4.1): Azure Kinect DK at 30 FPS, joints from the Kinect body
#   tracking SDK. Skeleton joints against marker capture are off by ~1–3 cm (Albert et al. 2020,
#   "Evaluation of the pose tracking performance of the Azure Kinect and Kinect v2", Sensors
#   20(18)): 1 cm frame-to-frame noise plus a 1 cm slowly varying bias of the skeleton fit; rare
#   lost frames and joint flips.
# - depthcam30: HINT (Sec. 3): a bright LED on the hand tracked in the image and the depth point
#   cloud. Consumer depth cameras have a depth RMS error of a few mm at ~1 m, growing with range:
#   5 mm white noise, 3 mm drift. The LED turns away or is occluded now and then (dropouts of ~4
#   frames); "flying pixels" at depth edges give occasional outliers.
# - mediapipe30: MEDIRL (Mitra et al., Sec. III-C, IV-A): Google MediaPipe hand tracking from one
#   camera, data at 30 Hz. MEDIRL re-tracks because of "noisy and spurious trajectories tracked
#   due to fast and quick hand motion" (Sec. V; accuracy drops 25 % without re-tracking): 1.8 cm
#   noise (monocular depth), 1 cm drift, frequent lost frames during fast motion and frequent
#   outliers.
_ErrorModel = tuple[float, float, float, float, float, float, float]
#: Error models: name -> (rate_hz, noise_std_m, drift_std_m, dropout_rate, dropout_mean_frames,
#: spike_rate, spike_std_m); no latency, drift time constant 1 s.
_ERROR_MODELS: dict[str, _ErrorModel] = {
    "none": (0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
    "vicon120": (120.0, 0.0005, 0.0, 0.0, 1.0, 0.0, 0.0),
    "kinect30": (30.0, 0.010, 0.010, 0.002, 3.0, 0.002, 0.05),
    "depthcam30": (30.0, 0.005, 0.003, 0.01, 4.0, 0.005, 0.03),
    "mediapipe30": (30.0, 0.018, 0.010, 0.03, 5.0, 0.03, 0.08),
}
_DESCRIPTIONS: dict[str, str] = {
    "none": "ideal tracker: the true motion at the input's (layout's) rate",
    "vicon120": "Vicon marker capture at 120 Hz (PFT Sec. VI); 0.5 mm noise per axis",
    "kinect30": "Azure Kinect body tracking at 30 FPS (FST-Trans Sec. 4.1); ~1 cm noise",
    "depthcam30": "LED + depth camera at 30 Hz (HINT Sec. 3); 5 mm noise, occasional dropouts",
    "mediapipe30": "MediaPipe hand tracking at 30 Hz (MEDIRL Sec. III-C); noisy, drops, spikes",
}
#: The built-in trackers by name.
SENSORS: dict[str, SensorPreset] = {
    name: SensorPreset(name, *numbers, description=_DESCRIPTIONS[name])
    for name, numbers in _ERROR_MODELS.items()
}
SENSOR_NAMES: tuple[str, ...] = tuple(SENSORS)


def get_sensor(name: str | SensorPreset) -> SensorPreset:
    """The preset called `name` (a `SensorPreset` is returned as is).

    Raises:
        ValueError: for an unknown name, listing `SENSOR_NAMES`.
    """
    return lookup(SENSORS, name, SensorPreset, "sensor")


# -- resampling ------------------------------------------------------------------------------------


def _uniform_grid(t: np.ndarray, rate_hz: float) -> np.ndarray:
    dt = 1.0 / rate_hz
    n = math.floor((t[-1] - t[0]) * rate_hz + 1e-6) + 1
    grid = t[0] + np.arange(n) * dt
    if grid[-1] > t[-1]:  # within 1e-6 frames of the end: snap onto it
        grid[-1] = t[-1]
    return grid


def _is_uniform(t: np.ndarray, rate_hz: float) -> bool:
    if t.size < 2:
        return True
    return bool(np.allclose(np.diff(t), 1.0 / rate_hz, rtol=1e-9, atol=1e-12))


def _interp(t: np.ndarray, y: np.ndarray, q: np.ndarray, kind: Interpolation) -> np.ndarray:
    """Interpolate (T, ...) samples `y` at times `t` onto query times `q`.

    Each scalar channel is interpolated over its runs of consecutive finite samples; a query time
    not inside such a run (its bracketing samples include a NaN one) gives NaN.
    """
    shape = y.shape[1:]
    flat = y.reshape(t.size, -1)
    out = np.full((q.size, flat.shape[1]), np.nan)
    finite = np.isfinite(flat)
    eps = 1e-9 * (float(np.min(np.diff(t))) if t.size > 1 else 1.0)
    # channels sharing a NaN pattern (usually all of them) are interpolated together
    patterns, inverse = np.unique(finite.T, axis=0, return_inverse=True)
    for p_idx, pattern in enumerate(patterns):
        cols = np.flatnonzero(inverse.reshape(-1) == p_idx)
        idx = np.flatnonzero(pattern)
        if idx.size == 0:
            continue
        breaks = np.flatnonzero(np.diff(idx) > 1)
        for run in np.split(idx, breaks + 1):
            t0, t1 = t[run[0]], t[run[-1]]
            sel = (q >= t0 - eps) & (q <= t1 + eps)
            if not sel.any():
                continue
            ys = flat[run][:, cols]
            if run.size == 1:
                out[np.ix_(sel, cols)] = ys[0]
            elif kind == "linear" or run.size == 2:
                qq = np.clip(q[sel], t0, t1)
                out[np.ix_(sel, cols)] = np.stack(
                    [np.interp(qq, t[run], ys[:, c]) for c in range(cols.size)], axis=1
                )
            else:
                spline = CubicSpline(t[run], ys, axis=0)
                out[np.ix_(sel, cols)] = spline(np.clip(q[sel], t0, t1))
    return out.reshape((q.size, *shape))


def _arrays(traj: ReachTrajectory) -> dict[str, np.ndarray | None]:
    return {"hand": traj.hand, "joints": traj.joints, "arm_angles": traj.arm_angles}


def resample(
    traj: ReachTrajectory, rate_hz: float, *, kind: Interpolation = "cubic"
) -> ReachTrajectory:
    """`traj` on a uniform clock from ``t[0]`` to (at most) ``t[-1]`` at `rate_hz` Hz.

    Every array (hand, joints, arm_angles) is interpolated (`kind`: ``cubic`` spline or
    ``linear``); NaN frames stay NaN: a new frame whose neighbouring input frames include a NaN one
    is NaN. ``meta['rate_hz']`` is set to `rate_hz`. When `traj` is already uniform at `rate_hz`,
    its arrays are returned unchanged (exact identity).
    """
    if not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ValueError(f"rate_hz must be a finite number > 0 (Hz), got {rate_hz!r}")
    if kind not in INTERPOLATIONS:
        raise ValueError(f"unknown interpolation {kind!r}; expected one of {INTERPOLATIONS}")
    meta = {**traj.meta, "rate_hz": float(rate_hz)}
    if _is_uniform(traj.t, rate_hz):
        return traj.replace(meta=meta)
    grid = _uniform_grid(traj.t, float(rate_hz))
    new = {
        k: None if a is None else _interp(traj.t, a, grid, kind) for k, a in _arrays(traj).items()
    }
    return traj.replace(t=grid, meta=meta, **new)


# -- the error model -------------------------------------------------------------------------------


def _dropout_mask(n: int, preset: SensorPreset, rng: np.random.Generator) -> np.ndarray:
    """(n,) bool, True on dropped frames: bursts starting w.p. ``dropout_rate`` per frame."""
    starts = rng.random(n) < preset.dropout_rate
    lengths = rng.geometric(1.0 / preset.dropout_mean_frames, size=n)
    mask = np.zeros(n, dtype=bool)
    i = 0
    while i < n:
        if starts[i]:
            mask[i : i + lengths[i]] = True
            i += int(lengths[i])
        else:
            i += 1
    return mask


def _point_error(
    n: int, n_points: int, dt_s: float, preset: SensorPreset, rng: np.random.Generator
) -> np.ndarray:
    """(n, n_points, 3) position error: white noise + Gauss–Markov drift + spikes."""
    err = rng.normal(0.0, preset.noise_std_m, size=(n, n_points, 3))
    # drift: x[k+1] = a x[k] + sqrt(1 - a²) σ w[k], stationary std σ, correlation time tau
    w = rng.normal(0.0, 1.0, size=(n, n_points, 3))
    if preset.drift_std_m > 0:
        a = math.exp(-dt_s / preset.drift_tau_s) if dt_s > 0 else 1.0
        b = math.sqrt(max(0.0, 1.0 - a * a))
        drift = np.empty_like(w)
        drift[0] = w[0]
        if n > 1:
            drift[1:] = lfilter([b], [1.0, -a], w[1:], axis=0, zi=a * w[:1])[0]
        err += preset.drift_std_m * drift
    is_spike = rng.random((n, n_points)) < preset.spike_rate
    spikes = rng.normal(0.0, preset.spike_std_m, size=(n, n_points, 3))
    err += np.where(is_spike[..., None], spikes, 0.0)
    return err


def _hand_joint(traj: ReachTrajectory) -> int | None:
    """Index of the joint the hand point coincides with (e.g. ``hand_r``), if any."""
    if traj.joints is None:
        return None
    ok = np.all(np.isfinite(traj.hand), axis=1)
    if not ok.any():
        return None
    for j in range(traj.joints.shape[1]):
        if np.allclose(traj.joints[ok, j], traj.hand[ok], rtol=0.0, atol=1e-9):
            return j
    return None


def apply_sensor(
    traj: ReachTrajectory, sensor: str | SensorPreset, rng: np.random.Generator
) -> ReachTrajectory:
    """What `sensor` records of the true reach `traj` (see the module docstring for the model).

    The result is on the sensor's clock (``rate_hz``; preset ``none`` keeps the input clock), with
    noise, drift and spikes on ``hand`` and each joint, angle noise on ``arm_angles`` and dropouts
    as whole NaN frames. When the hand coincides with a joint (``hand_r`` in synthesized data) it
    gets that joint's error, so the two stay consistent. ``meta`` gains ``sensor``, ``rate_hz`` and
    ``clean`` (False unless the preset adds no error). The input is not changed; the output is a
    deterministic function of `traj`, the preset and the state of `rng`.
    """
    preset = get_sensor(sensor)
    if not isinstance(rng, np.random.Generator):
        raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if preset.rate_hz > 0:
        base, rate = resample(traj, preset.rate_hz), preset.rate_hz
    else:
        base, rate = traj, traj.rate_hz
    t = base.t
    arrays = _arrays(base)
    if preset.latency_s > 0:  # the frame at t reports the motion at t - latency
        q = np.maximum(t - preset.latency_s, traj.t[0])
        arrays = {
            k: None if a is None else _interp(traj.t, a, q, "cubic")
            for k, a in _arrays(traj).items()
        }
    n = t.size
    dt = float(np.median(np.diff(t))) if n > 1 else 0.0
    # fixed draw order: dropouts, hand, joints, angles
    dropped = _dropout_mask(n, preset, rng)
    hand = np.array(arrays["hand"]) + _point_error(n, 1, dt, preset, rng)[:, 0]
    joints = arrays["joints"]
    if joints is not None:
        joints = np.array(joints) + _point_error(n, joints.shape[1], dt, preset, rng)
        j = _hand_joint(base)
        if j is not None:
            hand = joints[:, j].copy()
    angles = arrays["arm_angles"]
    if angles is not None:
        ang_std = math.sqrt(2.0) * preset.noise_std_m / _SEGMENT_M
        angles = np.array(angles) + rng.normal(0.0, ang_std, size=angles.shape)
    hand[dropped] = np.nan
    if joints is not None:
        joints[dropped] = np.nan
    if angles is not None:
        angles[dropped] = np.nan
    clean = preset.is_ideal and bool(traj.meta.get("clean", True))
    meta = {**traj.meta, "sensor": preset.name, "rate_hz": float(rate), "clean": clean}
    return base.replace(hand=hand, joints=joints, arm_angles=angles, meta=meta)
