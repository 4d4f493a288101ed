"""One reach as the network sees it, frame by frame: the filter, the reach frame and the GRU's
clock. `ReachEncoder` is used both online (`PopNet.update`) and to build the training examples
(`encode_reach`), so the network is trained on exactly the inputs it gets when streamed.

The GRU steps on its own clock (``tick_s``): ticks at τ_i = i·tick_s after the first valid
frame; when a frame arrives, every tick up to its time is stepped with the frame's filtered
state (and the tick's time τ_i as the time input), so the network sees the same sequence at
30 Hz and at 120 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from baselines.popnet.config import PopNetConfig
from baselines.popnet.features import HandFilter, hand_features, reach_frame
from human_models import ReachTrajectory


@dataclass
class FrameInputs:
    """What the scorer reads at one frame: the hand's displacement `d` (3,) m and velocity `v`
    (3,) m/s in the reach frame, and the number of GRU ticks so far."""

    d: np.ndarray
    v: np.ndarray
    n_ticks: int


class ReachEncoder:
    """The inputs of one reach (module docstring); `targets` (K, 3) m, world frame."""

    def __init__(self, config: PopNetConfig, targets: np.ndarray) -> None:
        self.cfg = config
        self.targets = np.asarray(targets, dtype=np.float64)
        self.filter = HandFilter(
            config.filter, config.noise_m, config.accel_psd, config.gate_chi2, config.max_rejects
        )
        self.t_first: float | None = None
        self.p0: np.ndarray | None = None
        self.rot: np.ndarray | None = None
        self.t0: np.ndarray | None = None  # (K, 3) targets from the start, reach frame
        self.n_ticks = 0

    def step(self, t: float, hand: np.ndarray) -> tuple[list[np.ndarray], FrameInputs | None]:
        """The frame at `t` (s): the GRU inputs of the ticks it completes, and the scorer's
        inputs (None before the first valid frame)."""
        st = self.filter.step(t, hand)
        if st is None:
            return [], None
        if self.p0 is None:
            self.t_first = float(t)
            self.p0 = st.pos.copy()
            self.rot = reach_frame(self.p0, self.targets)
            self.t0 = (self.targets - self.p0) @ self.rot.T
        assert self.rot is not None and self.t_first is not None
        d = self.rot @ (st.pos - self.p0)
        v = self.rot @ st.vel
        trel = float(t) - self.t_first
        ticks = []
        while self.n_ticks * self.cfg.tick_s <= trel:
            tau = self.n_ticks * self.cfg.tick_s
            ticks.append(
                hand_features(d, v, np.asarray(st.pos_std), np.asarray(tau), self.cfg.scale_m)
            )
            self.n_ticks += 1
        return ticks, FrameInputs(d, v, self.n_ticks)


@dataclass
class Example:
    """One training reach: GRU inputs `x` (N, N_HAND) on the tick clock; per frame from the
    first valid one: `tick` (F,) index of the GRU output it reads, `d`, `v` (F, 3); the targets
    `t0` (K, 3) (reach frame, m) and the `label`."""

    x: np.ndarray
    tick: np.ndarray
    d: np.ndarray
    v: np.ndarray
    t0: np.ndarray
    label: int


def encode_reach(
    config: PopNetConfig, traj: ReachTrajectory, targets: np.ndarray
) -> Example | None:
    """The `Example` of `traj` (None when it has no valid hand frame)."""
    enc = ReachEncoder(config, targets)
    xs: list[np.ndarray] = []
    tick, ds, vs = [], [], []
    t = traj.t - traj.t[0]
    for i in range(len(traj)):
        new, inp = enc.step(float(t[i]), traj.hand[i])
        xs.extend(new)
        if inp is not None:
            tick.append(inp.n_ticks - 1)
            ds.append(inp.d)
            vs.append(inp.v)
    if not xs or enc.t0 is None:
        return None
    return Example(
        x=np.stack(xs).astype(np.float32),
        tick=np.asarray(tick, dtype=np.int64),
        d=np.asarray(ds, dtype=np.float32),
        v=np.asarray(vs, dtype=np.float32),
        t0=enc.t0.astype(np.float32),
        label=int(traj.target),
    )
