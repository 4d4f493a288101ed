"""Where a leaderboard run's time goes, per predictor: a table and a stacked-bar figure.

Usage::

    python benchmarks/suite_profile.py [--suite quick] [--tasks T ...] [--predictors P ...]
        [--json out.json] [--figure out.svg]

The suite runs in this process (one worker, no cell cache, online episodes on, results not
stored) with a timer around each part of a cell; a part's seconds are exclusive (a sandbox call
inside a stream counts as a sandbox call, not twice):

- ``data``: preparing the task's reaches (synthesis, split; cached per task and seed);
- ``fit``: the sandboxed ``fit`` round trip;
- ``validation stream`` / ``test stream``: streaming the reaches through the predictor;
- ``rule replay``: scoring the commit-rule grid on the validation beliefs;
- ``env confirmation``: the best rules' validation episodes in the env;
- ``paired episodes``: the test episodes under the tuned rule;
- ``reference episodes``: the never-commit and oracle returns (cached per task and seed);
- ``sandbox calls``: parent–child round trips (child compute and pipe) not counted above;
- ``other``: the rest of the cell (start-up of the child, the cell's records);
- ``scoring``: a task's scores and their bootstrap intervals, from its cells;
- ``rendering``: the board's tables and figures from the run's records (once, not per
  predictor).

It prints the seconds per predictor and part, the share of each part, and the wall time.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import json
import sys
import tempfile
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

PARTS = (
    "data",
    "fit",
    "validation stream",
    "rule replay",
    "env confirmation",
    "test stream",
    "paired episodes",
    "reference episodes",
    "sandbox calls",
    "other",
    "scoring",
)


class Profile:
    """Exclusive seconds per (predictor, part), from nested timers."""

    def __init__(self) -> None:
        self.seconds: dict[str, dict[str, float]] = defaultdict(lambda: dict.fromkeys(PARTS, 0.0))
        self.predictor = "?"
        self._stack: list[list[Any]] = []  # [part, start, seconds of the children]

    @contextlib.contextmanager
    def part(self, name: str) -> Iterator[None]:
        """Time the block as `name` (an enclosing ``reference episodes`` keeps its name)."""
        if any(f[0] == "reference episodes" for f in self._stack):
            name = "reference episodes"
        frame = [name, time.perf_counter(), 0.0]
        self._stack.append(frame)
        try:
            yield
        finally:
            self._stack.pop()
            took = time.perf_counter() - frame[1]
            self.seconds[self.predictor][name] += took - frame[2]
            if self._stack:
                self._stack[-1][2] += took


def _wrap(owner: Any, attr: str, label: Callable[..., str], prof: Profile) -> None:
    fn = getattr(owner, attr)

    @functools.wraps(fn)
    def timed(*args: Any, **kwargs: Any) -> Any:
        with prof.part(label(*args, **kwargs)):
            return fn(*args, **kwargs)

    setattr(owner, attr, timed)


def _per_entry(fn: Callable[..., Any], part: str, prof: Profile) -> Callable[..., Any]:
    """`fn(entry, ...)` timed as `part` of that entry's predictor."""

    def timed(entry: Any, *args: Any, **kwargs: Any) -> Any:
        prof.predictor = entry.name
        with prof.part(part):
            return fn(entry, *args, **kwargs)

    return timed


def instrument(prof: Profile) -> None:
    """Put the timers of `PARTS` around the leaderboard's functions (this process only)."""
    from leaderboard.execution import predictor_cell
    from leaderboard.protocol import online, tuning
    from leaderboard.trust import sandbox

    last: dict[str, Any] = {}
    prepare = predictor_cell.prepare_task

    def prepared(*args: Any, **kwargs: Any) -> Any:
        with prof.part("data"):
            last["data"] = prepare(*args, **kwargs)
        return last["data"]

    predictor_cell.prepare_task = prepared
    predictor_cell.run_seed_cell = _per_entry(predictor_cell.run_seed_cell, "other", prof)
    predictor_cell.assemble_task = _per_entry(predictor_cell.assemble_task, "scoring", prof)

    def stream_label(sb: Any, reaches: Any, priors: Any = None) -> str:
        data = last.get("data")
        return "validation stream" if data is not None and reaches is data.val else "test stream"

    _wrap(sandbox.SandboxedPredictor, "stream", stream_label, prof)
    _wrap(sandbox.SandboxedPredictor, "fit", lambda *a, **k: "fit", prof)
    _wrap(sandbox.SandboxedPredictor, "_call", lambda *a, **k: "sandbox calls", prof)
    _wrap(tuning, "replay_returns", lambda *a, **k: "rule replay", prof)
    _wrap(tuning, "run_plan", lambda *a, **k: "env confirmation", prof)
    _wrap(online, "run_plan", lambda *a, **k: "paired episodes", prof)
    _wrap(online, "references", lambda *a, **k: "reference episodes", prof)


def run(suite_name: str, tasks: list[str] | None, predictors: list[str] | None) -> dict[str, Any]:
    """Run the suite under the timers; the seconds per predictor and part, and the wall time."""
    from leaderboard import builtin_entries, render, run_suite, save_result
    from leaderboard.protocol.suites import get_suite

    suite = get_suite(suite_name)
    if tasks:
        picked = tuple(suite.task(t) for t in tasks)
        suite = suite.with_tasks(picked, "tasks=" + ",".join(tasks))
    prof = Profile()
    instrument(prof)
    t0 = time.perf_counter()
    records = run_suite(builtin_entries(predictors), suite, workers=1, progress=True)
    wall = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t1 = time.perf_counter()
        for rec in records:
            save_result(rec, Path(tmp) / "results")
        render(Path(tmp) / "results", Path(tmp) / "BOARD.md", Path(tmp) / "index.html")
        rendering = time.perf_counter() - t1
    return {
        "suite": suite_name,
        "tasks": [t.name for t in suite.tasks],
        "wall_s": wall,
        "rendering_s": rendering,
        "seconds": {k: dict(v) for k, v in prof.seconds.items()},
    }


def table(out: dict[str, Any]) -> str:
    """The seconds as a Markdown table (a row per predictor, a column per part, and totals)."""
    rows = out["seconds"]
    total = {p: sum(r[p] for r in rows.values()) for p in PARTS}
    grand = sum(total.values())
    lines = [
        "| predictor | " + " | ".join(PARTS) + " | total |",
        "|---|" + "---:|" * (len(PARTS) + 1),
    ]
    for name, r in sorted(rows.items()):
        lines.append(
            f"| {name} | "
            + " | ".join(f"{r[p]:.1f}" for p in PARTS)
            + f" | {sum(r.values()):.1f} |"
        )
    lines.append(
        "| **all** | " + " | ".join(f"{total[p]:.1f}" for p in PARTS) + f" | {grand:.1f} |"
    )
    lines.append(
        "| share % | " + " | ".join(f"{100 * total[p] / grand:.0f}" for p in PARTS) + " | 100 |"
    )
    lines.append(f"\nwall {out['wall_s']:.1f} s (1 worker), rendering {out['rendering_s']:.1f} s")
    return "\n".join(lines)


def figure(out: dict[str, Any], path: Path) -> None:
    """A stacked bar per predictor: its seconds per part."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = sorted(out["seconds"])
    fig, ax = plt.subplots(figsize=(10, 4.5))
    bottom = np.zeros(len(names))
    for part in PARTS:
        vals = np.array([out["seconds"][n][part] for n in names])
        ax.bar(names, vals, bottom=bottom, label=part)
        bottom += vals
    ax.set_ylabel("seconds (one worker)")
    ax.set_title(f"{out['suite']} suite: where a cell's time goes")
    ax.tick_params(axis="x", rotation=45)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, format=path.suffix.lstrip(".") or "svg")
    plt.close(fig)
    tmp.replace(path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--suite", default="quick")
    ap.add_argument("--tasks", nargs="+", default=None)
    ap.add_argument("--predictors", nargs="+", default=None)
    ap.add_argument("--json", type=Path, default=None, help="write the seconds as JSON")
    ap.add_argument("--figure", type=Path, default=None, help="write the stacked bars (svg/png)")
    args = ap.parse_args(argv)
    out = run(args.suite, args.tasks, args.predictors)
    print(table(out))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))
    if args.figure:
        figure(out, args.figure)
    return 0


if __name__ == "__main__":
    sys.exit(main())
