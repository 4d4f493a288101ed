"""How long synthesis takes for each layout (median of repeats).

Run: python benchmarks/synth.py [--repeats 5]

Prints per layout the median wall time to synthesize its reaches (clean, at the layout's rate,
12 classes × 20 reaches at 120 Hz for sort_bins) and, as the reference measured in the same run,
the time of the hand paths alone (minimum-jerk via-point paths without the body's inverse
kinematics), with the ratio between the two.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from human_models import LAYOUT_NAMES, get_layout
from human_models.synthesis import synthesize, via_point_path


def _time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--n-per-class", type=int, default=20)
    args = ap.parse_args()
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
