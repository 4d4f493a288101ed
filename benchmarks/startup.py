"""Start-up time of the command line and of the package, against an empty interpreter.

Usage::

    python benchmarks/startup.py [--repeats 5]
    python benchmarks/startup.py --compare /tmp/startup_base [--repeats 5]

Times fresh processes of ``python -c pass`` (the reference), ``python -c "import reach_envs"``,
``reach-envs --help`` and ``reach-envs --version`` (the console script's ``main`` run by
``python -c``), each `--repeats`
times after one discarded warm-up, the commands taken in turn so that they share the same load.
Prints per command the median wall time and the median CPU time (user + system of the child,
less sensitive to other jobs on a shared machine), both in ms, and their ratio to the
reference measured in the same run.

``--compare ROOT`` also times the same commands on another checkout (e.g. a ``git worktree``
of an older commit; its root becomes the child's working directory, which comes first on its
``sys.path``) and prints the ratio this / other.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
HELP = "import sys; from leaderboard.cli.envs import main; sys.exit(main(sys.argv[1:]))"
COMMANDS = {
    "python -c pass": ["-c", "pass"],
    'python -c "import reach_envs"': ["-c", "import reach_envs"],
    "reach-envs --help": ["-c", HELP, "--help"],
    "reach-envs --version": ["-c", HELP, "--version"],
}


def run_once(args: list[str], cwd: Path) -> tuple[float, float]:
    """Wall and CPU (user + system) seconds of one fresh ``python`` process running `args`."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(
        [sys.executable, *args], cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    err = proc.stderr.read().decode(errors="replace") if proc.stderr else ""
    if proc.stderr:
        proc.stderr.close()
    if proc.returncode != 0:
        raise RuntimeError(f"{args} in {cwd} exited with {proc.returncode}:\n{err}")
    return wall, usage.ru_utime + usage.ru_stime


def measure(roots: list[Path], repeats: int) -> dict[tuple[Path, str], tuple[float, float]]:
    """(root, command) -> (median wall s, median CPU s) over `repeats` runs after a warm-up."""
    times: dict[tuple[Path, str], list[tuple[float, float]]] = {}
    for i in range(repeats + 1):
        for root in roots:
            for name, args in COMMANDS.items():
                result = run_once(args, root)
                if i > 0:  # the first round warms the file cache
                    times.setdefault((root, name), []).append(result)
    return {
        key: (statistics.median(w for w, _ in v), statistics.median(c for _, c in v))
        for key, v in times.items()
    }


def report(medians: dict[tuple[Path, str], tuple[float, float]], roots: list[Path]) -> str:
    """A Markdown table of the medians (ms), their ratios to ``python -c pass`` and, with two
    roots, the ratios of the first root's medians to the second's."""
    head = "| command | root | wall ms | × pass | CPU ms | × pass |"
    lines = [head, "|---|---|---:|---:|---:|---:|"]
    for name in COMMANDS:
        for root in roots:
            wall, cpu = medians[(root, name)]
            ref_wall, ref_cpu = medians[(root, "python -c pass")]
            lines.append(
                f"| {name} | {root} | {wall * 1e3:.0f} | {wall / ref_wall:.2f} "
                f"| {cpu * 1e3:.0f} | {cpu / ref_cpu:.2f} |"
            )
    if len(roots) == 2:
        lines += ["", "| command | wall this / other | CPU this / other |", "|---|---:|---:|"]
        for name in COMMANDS:
            (w1, c1), (w2, c2) = medians[(roots[0], name)], medians[(roots[1], name)]
            lines.append(f"| {name} | {w1 / w2:.3f} | {c1 / c2:.3f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=5, help="timed runs per command (default 5)")
    p.add_argument("--compare", type=Path, metavar="ROOT", help="another checkout to time too")
    args = p.parse_args(argv)
    if args.repeats < 1:
        p.error(f"--repeats must be >= 1, got {args.repeats}")
    roots = [ROOT]
    if args.compare is not None:
        other = args.compare.resolve()
        if not (other / "reach_envs" / "__init__.py").is_file():
            p.error(f"--compare {other}: no reach_envs package there; give a checkout's root")
        roots.append(other)
    print(f"python {sys.version.split()[0]}, {args.repeats} repeats", flush=True)
    print(report(measure(roots, args.repeats), roots))
    return 0


if __name__ == "__main__":
    sys.exit(main())
