"""``reach-envs twin``: synthesize a recorded dataset's twin and score it with the recorded
task's protocol, beside the recording (`human_models.twin`, `leaderboard.protocol.twin`)."""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path
from typing import Any

from leaderboard.cli import names
from leaderboard.cli.common import PREDICTOR_CHOICES, add_command, positive_int


def add_commands(commands: Any) -> None:
    """Add ``twin`` to the ``reach-envs`` subcommands `commands`."""
    p = add_command(
        commands,
        "twin",
        run_twin,
        "synthesize a twin of a fetched recorded dataset (its people, targets, "
        "reach counts, layout, rate and tracker) and, with --score, score it with "
        "the recorded task's protocol beside the recording",
    )
    p.add_argument(
        "names",
        nargs="+",
        choices=names.TWIN_DATASETS,
        metavar="NAME",
        help="the datasets, of %(choices)s (fetch each first)",
    )
    p.add_argument(
        "--population",
        default=None,
        metavar="POP",
        help="the people's population: a preset name of "
        "human_models.population.POPULATIONS or a spread (default: the default)",
    )
    p.add_argument("--seed", type=int, default=0, help="the twin's synthesis seed")
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="DIR",
        help="folder of the twin .npz files (default: $REACH_ENVS_DATA/NAME/)",
    )
    p.add_argument(
        "--score",
        action="store_true",
        help="score the twins (stored in the leaderboard's results) and compare "
        "with the recorded suite's records in --recorded",
    )
    p.add_argument(
        "--recorded",
        type=Path,
        default=None,
        metavar="DIR",
        help="results folder of the recorded suite's records (default: the store's)",
    )
    p.add_argument(
        "--predictors",
        nargs="+",
        default=None,
        choices=PREDICTOR_CHOICES,
        metavar="NAME",
        help="with --score: the predictors (default: the built-ins)",
    )
    p.add_argument("--workers", type=positive_int, default=1, help="cells run in parallel")
    p.add_argument(
        "--cells",
        type=Path,
        default=None,
        metavar="DIR",
        help="with --score: a cell cache folder, so a run again reuses finished cells "
        "(default: no cache)",
    )


def _population(text: str | None) -> Any:
    if text is None:
        return None
    try:
        return float(text)
    except ValueError:
        return text


def run_twin(args: argparse.Namespace) -> int:
    """Write each twin (and print its tracker and summary); with ``--score``, score and compare."""
    from human_models.datasets import data_home
    from human_models.datasets.summary import summary_text
    from leaderboard.protocol.twin import write_twin

    label = args.population or "default"
    paths = {}
    for name in args.names:
        folder = args.out if args.out is not None else data_home() / name
        path = folder / f"{name}-twin-{label}-s{args.seed}.npz"
        twin = write_twin(name, path, population=_population(args.population), seed=args.seed)
        rec, syn = (1000.0 * j for j in twin.jitter_m)
        print(f"{name} twin: {path}")
        print(
            f"tracker {twin.sensor.name}: {twin.sensor.rate_hz:g} Hz, noise "
            f"{1000 * twin.sensor.noise_std_m:.2f} mm, jitter {syn:.2f} mm "
            f"(recorded {rec:.2f} mm)"
        )
        print(summary_text(twin.dataset))
        paths[name] = path
    return _score(args, paths, label) if args.score else 0


def _score(args: argparse.Namespace, paths: dict[str, Path], label: str) -> int:
    """Run the twin suite, store and render its records, print the comparison tables."""
    from leaderboard import builtin_entries, render, run_suite, save_result
    from leaderboard.execution.cells import CellCache
    from leaderboard.protocol.store import load_results
    from leaderboard.protocol.twin import compare, comparison_markdown, twin_suite

    suite = twin_suite(paths, label)
    t0 = time.monotonic()
    cmd = "reach-envs " + " ".join(shlex.quote(a) for a in sys.argv[1:])
    cache = CellCache(args.cells) if args.cells is not None else None
    entries = builtin_entries(args.predictors)
    results = run_suite(entries, suite, workers=args.workers, command=cmd, cache=cache)
    wall = time.monotonic() - t0
    keep = [r for r in results if r["status"] != "failed"]
    for rec in keep:
        rec["suite_wall_s"] = round(wall, 1)
        save_result(rec)
    md, _html, _ = render()
    print(f"\n{suite.name} suite: {len(results)} predictor(s) in {wall:.0f} s; board: {md}")
    recorded, _ = load_results(args.recorded)
    for name in paths:
        print()
        print(comparison_markdown(compare(keep, recorded, name)))
    return 0 if len(keep) == len(results) else 1
