"""How long synthesis takes for each layout (median of repeats), and how much its subjects differ.

Run: python benchmarks/synth.py [--repeats 5]
     python benchmarks/synth.py --subjects [--spread 1.0]

Timing: prints per layout the median wall time to synthesize its reaches (clean, at the layout's
rate, 12 classes × 20 reaches at 120 Hz for sort_bins) and, as the reference measured in the same
run, the time of the hand paths alone (minimum-jerk via-point paths without the body's inverse
kinematics), with the ratio between the two.

``--subjects``: prints per layout, on ``synthesize(L, n_per_class=8, subjects=6,
sensor="kinect30")``, the between-subject SD of the mean start position (cm, per axis; RMS over
the layout's starts) next to the within-subject SD of the start position (cm, RMS over subjects
and starts), and the between- and within-subject SD of log movement time (≈ relative spread; the
duration relative to the mean of its start × target class). Chained reaches (which start where
the last one ended) are left out of the start spreads.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from human_models import LAYOUT_NAMES, ReachDataset, get_layout
from human_models.layouts import scene_rules
from human_models.synthesis import synthesize, via_point_path


def _time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def subject_spreads(ds: ReachDataset) -> dict[str, np.ndarray | float]:
    """Between/within-subject SD of the start position (m, per axis) and of log movement time."""
    chained = ds.layout.sequences and scene_rules(ds.layout).chained_starts
    free = [tr for tr in ds if not (chained and tr.meta.get("step", 0) > 0)]
    between, within = [], []
    for start in sorted({tr.start for tr in free}):
        per_subj = {}
        for tr in free:
            if tr.start == start:
                per_subj.setdefault(tr.subject, []).append(tr.hand[0])
        means = np.array([np.nanmean(v, axis=0) for v in per_subj.values()])
        between.append(np.nanvar(means, axis=0, ddof=1))
        within += [np.nanvar(v, axis=0, ddof=1) for v in per_subj.values() if len(v) > 1]
    cls: dict[tuple[int, int], list[float]] = {}
    for tr in ds:
        cls.setdefault((tr.start, tr.target), []).append(np.log(tr.meta["reach_duration_s"]))
    rel: dict[str, list[float]] = {}
    for tr in ds:
        mean = np.mean(cls[(tr.start, tr.target)])
        rel.setdefault(tr.subject, []).append(np.log(tr.meta["reach_duration_s"]) - mean)
    subj_means = [np.mean(v) for v in rel.values()]
    return {
        "between_start_m": np.sqrt(np.mean(between, axis=0)),
        "within_start_m": np.sqrt(np.mean(within, axis=0)) if within else np.full(3, np.nan),
        "between_log_mt": float(np.std(subj_means, ddof=1)),
        "within_log_mt": float(np.sqrt(np.mean([np.var(v, ddof=1) for v in rel.values()]))),
    }


def report_subjects(spread: float | None) -> None:
    """Prints `subject_spreads` for every layout (``spread`` None: synthesize's default)."""
    extra = {} if spread is None else {"population": spread}
    print(
        f"{'layout':10s} {'between start x/y/z [cm]':>26s} {'within start x/y/z [cm]':>25s} "
        f"{'between sd log MT':>18s} {'within sd log MT':>17s}"
    )
    for name in LAYOUT_NAMES:
        ds = synthesize(name, n_per_class=8, subjects=6, sensor="kinect30", **extra)
        r = subject_spreads(ds)
        b = "/".join(f"{100 * v:.1f}" for v in r["between_start_m"])
        w = "/".join(f"{100 * v:.1f}" for v in r["within_start_m"])
        print(
            f"{name:10s} {b:>26s} {w:>25s} {r['between_log_mt']:18.3f} {r['within_log_mt']:17.3f}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--n-per-class", type=int, default=20)
    ap.add_argument("--subjects", action="store_true", help="print the subject spreads instead")
    ap.add_argument("--spread", type=float, default=None, help="population spread (--subjects)")
    args = ap.parse_args()
    if args.subjects:
        report_subjects(args.spread)
        return
    print(
        f"{'layout':10s} {'reaches':>8s} {'frames':>8s} {'synth [ms]':>11s} "
        f"{'paths only [ms]':>16s} {'ratio':>6s}"
    )
    for name in LAYOUT_NAMES:
        lay = get_layout(name)
        n = 1 if name == "hint_grid" else args.n_per_class
        ds = synthesize(name, n_per_class=n, seed=0)
        frames = sum(len(tr) for tr in ds)
        synth = _time(lambda name=name, n=n: synthesize(name, n_per_class=n, seed=0), args.repeats)
        ends = [
            (
                tr.hand[0],
                tr.meta["via"],
                tr.hand[-1],
                tr.meta["reach_duration_s"],
                tr.meta["via_time_s"],
            )
            for tr in ds
        ]

        def paths(ends=ends, rate=lay.rate_hz):
            for p0, pv, p1, dur, tv in ends:
                via_point_path(p0, np.array(pv), p1, dur, tv, np.arange(int(dur * rate) + 1) / rate)

        ref = _time(paths, args.repeats)
        print(
            f"{name:10s} {len(ds):8d} {frames:8d} {synth * 1e3:11.1f} {ref * 1e3:16.1f} "
            f"{synth / ref:6.1f}"
        )


if __name__ == "__main__":
    main()
