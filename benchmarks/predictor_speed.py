"""Per-update latency of every registered predictor, and PFT's speed-up over a per-class loop.

    python benchmarks/predictor_speed.py [--reaches 20] [--predictors pft ...]

For ``sort_bins`` (12 motion classes, vicon120, 10 training reaches per class) and ``hint_grid``
(176 classes, depthcam30, 3 per class) every registered predictor is fitted and streamed test
reaches; the table gives the median and p99 of ``update`` in milliseconds. The learned models
(HINT, MEDIRL, FST-Trans, LTD-GCN) have their default sizes, the sizes the leaderboard runs, but
train for a step or two (`SHORT_TRAINING`): the cost of an update depends on the size of the
model, not on how long it trained. Any other predictor without a default here uses its
``"tiny"`` preset. PFT is then compared with `LoopPFT`, a straightforward implementation of the
same maths with a Python loop over the classes (numpy within a class), measured in the same run
on the same frames; the two are checked to give the same posterior.

Aims, one core: PFT <= 0.1 ms/update for 12 classes and <= 1 ms for 176 (the PFT paper needed
4.96 ms multithreaded for 12 classes, Pérez-D'Arpino & Shah 2015, Table I); <= 1 ms per update
for HINT and MEDIRL, <= 10 ms per forecast for FST-Trans (by default it forecasts at every
update).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from baselines.base import Predictor, frames_of
from baselines.features import FeatureStream
from baselines.pft import PFT
from baselines.registry import available, make
from human_models import ReachDataset
from human_models.synthesis import synthesize

#: predictors benchmarked with their default config (no training to cut short)
FULL_CONFIG = {
    "pft",
    "gmm",
    "constant_velocity",
    "nearest_direction",
    "zero_velocity",
    "random",
    "oracle",
    "inverse_planning",
    "popnet",  # default: the shipped network, calibrated on the training reaches
}
#: learned models at their default size with training cut short (latency only)
SHORT_TRAINING: dict[str, dict[str, object]] = {
    "hint": {"epochs": 2, "progress": False},
    "medirl": {"irl_iterations": 2, "lstm_epochs": 2, "progress": False},
    "fst_trans": {"epochs": 1, "progress": False},
    "ltd_gcn": {"epochs": 1, "progress": False},
}


class LoopPFT:
    """PFT's online step written plainly: a Python loop over classes (reference for speed)."""

    def __init__(self, pft: PFT) -> None:
        lib = pft.library
        self.mu = [lib["mu"][c, :n] for c, n in enumerate(lib["lengths"])]
        cov = [lib["cov"][c, :n] for c, n in enumerate(lib["lengths"])]
        self.inv = [np.linalg.inv(s) for s in cov]
        d = self.mu[0].shape[1]
        self.g = [0.5 * (d * np.log(2 * np.pi) + np.linalg.slogdet(s)[1]) for s in cov]
        self.max_step = pft.config.max_step
        assert pft.fitted_layout is not None
        self.stream = FeatureStream(pft.fitted_layout, pft.config.features)

    def reset(self, log_prior: np.ndarray) -> None:
        """Start a reach with the (C,) class log prior `log_prior`."""
        self.log_prior = log_prior
        self.cols: list[np.ndarray | None] = [None] * len(self.mu)
        self.k = 0
        self.stream.reset()
        self.last = log_prior

    def update(self, frame) -> np.ndarray:
        f = self.stream(frame)
        if f is None:  # dropout: belief unchanged
            return self.last
        self.k += 1
        out = np.empty(len(self.mu))
        for c in range(len(self.mu)):
            dlt = f - self.mu[c]
            cost = 0.5 * np.einsum("li,lij,lj->l", dlt, self.inv[c], dlt) + self.g[c]
            prev = self.cols[c]
            if prev is None:
                col = np.full(len(cost), np.inf)
                col[0] = cost[0]
            else:
                best = prev.copy()
                for s in range(1, self.max_step + 1):
                    best[s:] = np.minimum(best[s:], prev[:-s])
                col = best + cost
            self.cols[c] = col
            out[c] = self.log_prior[c] - col.min() / self.k
        self.last = out
        return out


def _latency(pred: Predictor, test: ReachDataset, reaches: int) -> np.ndarray:
    out = []
    for traj in list(test)[:reaches]:
        pred.reset(test.layout, start=traj.start if traj.start >= 0 else None)
        if pred.uses_label:
            pred.set_label(traj.target)
        for f in frames_of(traj):
            t0 = time.perf_counter()
            pred.update(f)
            out.append(time.perf_counter() - t0)
    return 1e3 * np.array(out)


def _predictor(name: str, scene: str) -> tuple[Predictor, str]:
    """The predictor `name` as benchmarked in `scene`, and its tag in the table."""
    if name == "gmm" and scene == "hint_grid":
        return make(name, max_components=2), ""
    if name in FULL_CONFIG:
        return make(name), ""
    if name in SHORT_TRAINING:
        return make(name, **SHORT_TRAINING[name]), " (default size, short training)"
    return make(name, preset="tiny"), " (tiny preset)"


def _against_loop(pred: PFT, test: ReachDataset, reaches: int) -> tuple[float, float]:
    """Median ms per update of `pred` and of `LoopPFT` on the same frames (checked equal)."""
    loop = LoopPFT(pred)
    fast_t, loop_t = [], []
    for traj in list(test)[:reaches]:
        pred.reset(test.layout, start=None)
        loop.reset(pred.class_log_posterior())
        for f in frames_of(traj):
            t0 = time.perf_counter()
            pred.update(f)
            t1 = time.perf_counter()
            ref = loop.update(f)
            t2 = time.perf_counter()
            fast_t.append(t1 - t0)
            loop_t.append(t2 - t1)
        got = pred.class_log_posterior()
        ok = np.isfinite(ref)
        assert np.allclose(got[ok], ref[ok], rtol=1e-7, atol=1e-7), "loop differs"
    return float(np.median(fast_t)) * 1e3, float(np.median(loop_t)) * 1e3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reaches", type=int, default=20, help="test reaches per scene")
    ap.add_argument("--predictors", nargs="+", default=None, help="only these (default: all)")
    args = ap.parse_args()
    import torch
    from threadpoolctl import threadpool_limits

    torch.set_num_threads(1)
    threadpool_limits(1)  # one core: numpy's BLAS too (a small product is noisier on two)
    scenes = {
        "sort_bins": (synthesize("sort_bins", 15, sensor="vicon120", seed=0), 10),
        "hint_grid": (synthesize("hint_grid", 4, sensor="depthcam30", seed=0), 3),
    }
    print("| scene | classes | predictor | median ms/update | p99 ms/update | fit s |")
    print("|---|---|---|---|---|---|")
    pft_speedups = []
    for scene, (data, n_train) in scenes.items():
        train, test = data.split("random", n_train_per_class=n_train, seed=0)
        n_classes = data.layout.n_motion_classes
        for name in args.predictors or available():
            t0 = time.perf_counter()
            try:
                pred, tag = _predictor(name, scene)
                pred.fit(train)
            except Exception as exc:  # report, keep benchmarking the others
                print(f"| {scene} | {n_classes} | {name} | skipped: {exc!r:.60} | | |")
                continue
            fit_s = time.perf_counter() - t0
            lat = _latency(pred, test, args.reaches)
            print(
                f"| {scene} | {n_classes} | {name}{tag} | {np.median(lat):.4f} | "
                f"{np.percentile(lat, 99):.4f} | {fit_s:.1f} |"
            )
            if isinstance(pred, PFT):
                pft_speedups.append((scene, n_classes, *_against_loop(pred, test, args.reaches)))
    print("\n| scene | classes | PFT vectorized median ms | per-class loop median ms | speed-up |")
    print("|---|---|---|---|---|")
    for scene, n, fast, loop in pft_speedups:
        print(f"| {scene} | {n} | {fast:.4f} | {loop:.4f} | {loop / fast:.1f}x |")


if __name__ == "__main__":
    main()
