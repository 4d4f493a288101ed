"""What the jail and the byte protocol cost: the same work on this code and on the code before
them, side by side in one run.

    python benchmarks/sandbox_overhead.py [--old /tmp/sb_old] [--old-commit 6d3583c]
                                          [--repeats 2] [--workers 2] [--updates 2000]
                                          [--predictors NAME ...]

``--old`` is a copy of the code at ``--old-commit`` (default 6d3583c, the sandbox before the
jail; made with ``git archive`` when the folder does not exist). Each measurement runs in a
fresh interpreter with that copy or this repository first on ``PYTHONPATH``, alternating old and
new ``--repeats`` times:

1. **round trip**: a submission (the nearest-direction reference, loaded by file path, so it
   takes the per-frame path) is started, fitted and sent ``--updates`` frames; the median of
   the parent's ``update`` call (milliseconds), and the start-up (spawn, imports, jail, build);
2. **quick suite**: `run_suite` of every built-in (or ``--predictors``) on the quick suite with
   ``--workers`` processes, wall-clock seconds.

It prints the medians and new/old ratios; the target is at most 10 % longer for the suite.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OLD_COMMIT = "6d3583c"

_ROUND_TRIP = """
import json, sys, time
import numpy as np
from baselines.base import frames_of
from human_models.layouts import get_layout
from human_models.synthesis import synthesize
from leaderboard import FactorySpec, Limits, SandboxedPredictor  # both trees export them
n = int(sys.argv[1])
lay = get_layout("sort_bins")
ds = synthesize(lay, n_per_class=3, subjects=2, seed=0)
frames = [f for tr in ds for f in frames_of(tr)]
t0 = time.perf_counter()
sb = SandboxedPredictor(FactorySpec(sys.argv[2]), Limits(600, 3072)).start()
start_s = time.perf_counter() - t0
sb.fit(ds)
ms = []
sb.reset(lay)
for i in range(n):
    t = time.perf_counter()
    sb.update(frames[i % len(frames)])
    ms.append((time.perf_counter() - t) * 1e3)
sb.close()
print(json.dumps({"update_ms": float(np.median(ms)), "start_s": start_s}))
"""

_SUITE = """
import json, sys, time
from leaderboard import builtin_entries, get_suite, run_suite  # both trees export them
names = json.loads(sys.argv[2]) or None
t0 = time.perf_counter()
recs = run_suite(builtin_entries(names), get_suite("quick"), workers=int(sys.argv[1]),
                 progress=False)
bad = [r["name"] for r in recs if r["status"] != "ok"]
print(json.dumps({"suite_s": time.perf_counter() - t0, "failed": bad}))
"""


def _ensure_old(path: Path, commit: str) -> None:
    if (path / "leaderboard").is_dir():
        return
    path.mkdir(parents=True, exist_ok=True)
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", commit], check=True, capture_output=True
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(path)], input=archive, check=True)


def _run(code: str, tree: Path, *args: str) -> dict:
    env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
    out = subprocess.run(
        [sys.executable, "-c", code, *args], env=env, capture_output=True, text=True, cwd=tree
    )
    if out.returncode != 0:
        raise RuntimeError(f"{tree}: {out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", type=Path, default=Path("/tmp/sb_old"))
    ap.add_argument("--old-commit", default=OLD_COMMIT, help="the commit --old is made from")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--updates", type=int, default=2000)
    ap.add_argument("--predictors", nargs="*", default=[])
    ap.add_argument("--no-suite", action="store_true", help="only the round trip")
    args = ap.parse_args(argv)
    _ensure_old(args.old, args.old_commit)
    trees = {"old": args.old.resolve(), "new": ROOT}
    rows: dict[str, dict[str, list[float]]] = {k: {} for k in trees}
    for rep in range(args.repeats):
        for side, tree in trees.items():
            spec = f"{tree}/tests/fixtures/bad_predictors.py:good"
            res = _run(_ROUND_TRIP, tree, str(args.updates), spec)
            if not args.no_suite:
                t = time.perf_counter()
                suite = _run(_SUITE, tree, str(args.workers), json.dumps(args.predictors))
                if suite["failed"]:
                    raise RuntimeError(f"{side}: failed entries {suite['failed']}")
                res["suite_s"] = suite["suite_s"]
                res["process_s"] = time.perf_counter() - t
            for key, val in res.items():
                rows[side].setdefault(key, []).append(float(val))
            print(f"repeat {rep + 1} {side}: {json.dumps(res)}", flush=True)
    print(f"\n{'measure':<12} {'old':>10} {'new':>10} {'new/old':>8}")
    for key in rows["new"]:
        old, new = (float(np.median(rows[s][key])) for s in ("old", "new"))
        print(f"{key:<12} {old:>10.4f} {new:>10.4f} {new / old:>8.3f}")


if __name__ == "__main__":
    main()
