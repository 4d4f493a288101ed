"""Compare two boards' result records field by field, timings and dates aside.

    python scripts/compare_boards.py docs/board reach-leaderboard [--suite quick]

Each folder is a leaderboard home (its ``results/``) or a results folder. Records are matched by
suite and predictor name (the newest of each, by ``created_utc``); every field but those of
`leaderboard.protocol.results.TIMING_FIELDS` must be equal. Prints one line per predictor (``same``,
or the differing fields with both values) and exits 1 when any differs or is missing from one side.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from leaderboard.protocol.results import without_timings


def _records(folder: Path, suite: str | None) -> dict[tuple[str, str], dict[str, Any]]:
    """The newest record per (suite, name) in `folder` (a home or a results folder)."""
    results = folder / "results" if (folder / "results").is_dir() else folder
    out: dict[tuple[str, str], dict[str, Any]] = {}
    for path in sorted(results.glob("*.json")):
        rec = json.loads(path.read_text())
        key = (rec["suite"]["name"], rec["name"])
        if suite not in (None, key[0]):
            continue
        if key not in out or rec["created_utc"] > out[key]["created_utc"]:
            out[key] = rec
    return out


def differences(a: Any, b: Any, path: str = "") -> list[str]:
    """Every path at which `a` and `b` differ, with both values (lists compared by index)."""
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += differences(a.get(k, "<missing>"), b.get(k, "<missing>"), f"{path}.{k}")
        return out
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        pairs = enumerate(zip(a, b, strict=True))
        return [d for i, (x, y) in pairs for d in differences(x, y, f"{path}[{i}]")]
    return [] if a == b else [f"{path}: {json.dumps(a)[:80]} != {json.dumps(b)[:80]}"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("first", type=Path)
    p.add_argument("second", type=Path)
    p.add_argument("--suite", default=None, help="only this suite's records")
    args = p.parse_args(argv)
    a, b = _records(args.first, args.suite), _records(args.second, args.suite)
    bad = 0
    for key in sorted(set(a) | set(b)):
        label = f"{key[0]} / {key[1]}"
        if key not in a or key not in b:
            print(f"{label}: only in {args.first if key in a else args.second}")
            bad += 1
            continue
        diff = differences(without_timings(a[key]), without_timings(b[key]))
        print(f"{label}: {'same' if not diff else f'{len(diff)} field(s) differ'}")
        for line in diff[:10]:
            print(f"    {line}")
        bad += bool(diff)
    print(f"{len(set(a) | set(b)) - bad} same, {bad} different or missing")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
