"""``--help`` time of every subcommand of ``reach-envs`` and ``reach-leaderboard``.

Usage::

    python benchmarks/cli_help.py [--repeats 5]

Times fresh processes of ``<program> <subcommand> --help`` (the console script's ``main`` run
by ``python -c``, as `startup.py` does), each `--repeats` times after one discarded warm-up,
the commands taken in turn so that they share the same load, and prints per command the median
wall time and the median CPU time (user + system of the child, less sensitive to other jobs on
a shared machine) in ms, then the slowest of each.
"""

from __future__ import annotations

import argparse
import statistics
import sys
from pathlib import Path

from startup import run_once  # benchmarks/startup.py: one timed fresh process

ROOT = Path(__file__).resolve().parents[1]
PROGRAMS = {"reach-envs": "leaderboard.cli.envs", "reach-leaderboard": "leaderboard.cli.board"}


def subcommands(module: str) -> list[str]:
    """The subcommand names of the parser `module.build_parser()` builds."""
    import importlib

    parser = importlib.import_module(module).build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return list(action.choices)


def commands() -> dict[str, list[str]]:
    """``"<program> <subcommand> --help"`` -> the ``python`` arguments that run it."""
    out = {}
    for program, module in PROGRAMS.items():
        main = f"import sys; from {module} import main; sys.exit(main(sys.argv[1:]))"
        for sub in subcommands(module):
            out[f"{program} {sub} --help"] = ["-c", main, sub, "--help"]
    return out


def measure(repeats: int) -> dict[str, tuple[float, float]]:
    """command -> (median wall s, median CPU s) over `repeats` runs after a warm-up round."""
    todo = commands()
    times: dict[str, list[tuple[float, float]]] = {name: [] for name in todo}
    for i in range(repeats + 1):
        for name, args in todo.items():
            result = run_once(args, ROOT)
            if i > 0:  # the first round warms the file cache
                times[name].append(result)
    return {
        name: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
        for name, v in times.items()
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="timed runs per command (default 5)")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    medians = measure(args.repeats)
    print(f"python {sys.version.split()[0]}, {args.repeats} repeats")
    print("| command | wall ms | CPU ms |\n|---|---:|---:|")
    for name, (wall, cpu) in medians.items():
        print(f"| `{name}` | {wall * 1e3:.0f} | {cpu * 1e3:.0f} |")
    wall_max = max(medians.items(), key=lambda kv: kv[1][0])
    cpu_max = max(medians.items(), key=lambda kv: kv[1][1])
    slowest = f"wall {wall_max[1][0] * 1e3:.0f} ms ({wall_max[0]})"
    print(f"\nslowest: {slowest}, CPU {cpu_max[1][1] * 1e3:.0f} ms ({cpu_max[0]})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
