"""What running the leaderboard's cells as Ray tasks costs: the quick suite on the local process
pool and on a new local Ray instance with the same CPUs, side by side in one run.

    python benchmarks/ray_overhead.py [--workers 2] [--repeats 1] [--predictors NAME ...]
                                      [--suite quick] [--json out.json]

Each measurement runs in a fresh interpreter (`run_suite` of every built-in, or
``--predictors``, with ``--workers`` pool processes, then with ``backend="ray"`` on a new local
instance of ``--workers`` CPUs: its start-up is counted), alternating local and Ray
``--repeats`` times, no cell cache. It prints the cell count, each wall time, the Ray/local
ratio of the medians (the target is at most 1.25) and whether the two gave the same scores
(records up to their timings).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from leaderboard.protocol.results import without_timings

ROOT = Path(__file__).resolve().parents[1]

_RUN = """
import json, sys, time
from leaderboard.execution.cells import make_cells
from leaderboard.execution.entries import builtin_entries
from leaderboard.execution.runner import run_suite
from leaderboard.protocol.suites import get_suite
if __name__ == "__main__":
    backend, workers, suite, names, out = sys.argv[1], int(sys.argv[2]), sys.argv[3], \\
        json.loads(sys.argv[4]), sys.argv[5]
    entries, suite = builtin_entries(names or None), get_suite(suite)
    t0 = time.perf_counter()
    recs = run_suite(entries, suite, workers=workers, backend=backend, progress=False)
    wall = time.perf_counter() - t0
    n = len(make_cells(entries, suite, online=True, seal=None))
    json.dump({"wall_s": wall, "cells": n, "records": recs}, open(out, "w"))
"""


def measure(backend: str, workers: int, suite: str, names: list[str]) -> dict:
    """One `run_suite` in a fresh interpreter: its wall seconds, cell count and records."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "run.json"
        cmd = [
            sys.executable,
            "-c",
            _RUN,
            backend,
            str(workers),
            suite,
            json.dumps(names),
            str(out),
        ]
        subprocess.run(cmd, check=True, cwd=tmp)
        return json.loads(out.read_text())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--workers", type=int, default=2, help="pool processes = Ray CPUs")
    ap.add_argument("--repeats", type=int, default=1, help="local/Ray pairs")
    ap.add_argument("--suite", default="quick", help="suite name")
    ap.add_argument("--predictors", nargs="+", default=[], help="built-ins (default: all)")
    ap.add_argument("--json", type=Path, default=None, help="also write the figures here")
    args = ap.parse_args(argv)
    walls: dict[str, list[float]] = {"local": [], "ray": []}
    same, cells = True, 0
    for _ in range(args.repeats):
        runs = {b: measure(b, args.workers, args.suite, args.predictors) for b in walls}
        for b, r in runs.items():
            walls[b].append(r["wall_s"])
            print(f"{b:5s}: {r['wall_s']:.1f} s", flush=True)
        cells = runs["local"]["cells"]
        local, ray = (without_timings(runs[k]["records"]) for k in ("local", "ray"))
        same &= local == ray
    med = {b: float(np.median(v)) for b, v in walls.items()}
    ratio = med["ray"] / med["local"]
    print(
        f"{args.suite} suite, {cells} cells, {args.workers} CPUs: local pool "
        f"{med['local']:.1f} s, Ray {med['ray']:.1f} s, ratio {ratio:.3f}; same scores: "
        f"{same}"
    )
    if args.json is not None:
        from human_models.fileio import atomic_write

        record = {
            "suite": args.suite,
            "cells": cells,
            "workers": args.workers,
            "walls_s": walls,
            "median_s": med,
            "ratio": ratio,
            "same_scores": same,
        }
        atomic_write(args.json, json.dumps(record, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
