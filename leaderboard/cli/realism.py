"""``reach-envs realism``: synthesized people beside recorded ones
(`leaderboard.protocol.realism`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from leaderboard.cli import names
from leaderboard.cli.common import (
    LAYOUT_CHOICES,
    PREDICTOR_CHOICES,
    SENSOR_CHOICES,
    add_command,
    positive_int,
)


def add_commands(commands: Any) -> None:
    """Add ``realism`` to the ``reach-envs`` subcommands `commands`."""
    p = add_command(
        commands,
        "realism",
        run_realism,
        "measure synthesized (and recorded) reaches side by side: table and figure",
    )
    p.add_argument(
        "--data",
        type=Path,
        default=None,
        help="a recorded file (load_recorded: .csv, .npz, .c3d); without it, the "
        "synthesized scenes alone",
    )
    p.add_argument(
        "--layout",
        nargs="+",
        default=None,
        choices=LAYOUT_CHOICES,
        metavar="NAME",
        help="with --data: the file's layout (default: fitted to the data); "
        "without: the scenes to synthesize (default: all)",
    )
    p.add_argument(
        "--dataset",
        default=None,
        choices=names.DATASETS,
        metavar="NAME",
        help="a public dataset fetched by `reach-envs fetch`, instead of --data",
    )
    p.add_argument(
        "--format",
        default="auto",
        choices=names.FORMATS,
        metavar="FORMAT",
        help="--data format, auto: by the file's suffix",
    )
    p.add_argument(
        "--units",
        default="m",
        choices=names.UNITS,
        metavar="UNIT",
        help="--data length unit of a CSV or C3D file",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=Path("out/realism"),
        help="folder for realism.md, realism.json and the figure",
    )
    p.add_argument(
        "--figure", type=Path, default=None, help="figure path (default: OUT/realism.png)"
    )
    p.add_argument(
        "--predictors",
        nargs="*",
        default=None,
        choices=PREDICTOR_CHOICES,
        metavar="NAME",
        help="registered predictors to score, tiny presets (default: "
        "leaderboard.protocol.realism.DEFAULT_PREDICTORS; none given: no scoring)",
    )
    _synthesis_arguments(p)
    p.add_argument("--folds", type=int, default=3, help="groups of held-out people")
    p.add_argument("--seed", type=int, default=0, help="synthesis, split and bootstrap seed")
    p.add_argument("--n-boot", type=positive_int, default=1000, help="bootstrap replicates")
    p.add_argument(
        "--population-spread",
        type=float,
        default=None,
        metavar="S",
        help="between-person spread of the synthesized people "
        "(human_models.population; 0 identical, 1 default, > 1 more diverse)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(
        flags={"layout": "--layout NAME", "units": "--units UNIT", "format": "--format FORMAT"}
    )


def _synthesis_arguments(p: argparse.ArgumentParser) -> None:
    """The synthesized population's options."""
    p.add_argument(
        "--sensor",
        default=None,
        choices=SENSOR_CHOICES,
        metavar="SENSOR",
        help="sensor preset of the synthesized reaches (default: the layout's)",
    )
    p.add_argument(
        "--subjects",
        type=positive_int,
        default=6,
        help="synthesized people per scene (without --data)",
    )
    p.add_argument(
        "--n-per-class",
        type=positive_int,
        default=12,
        help="synthesized reaches per motion class (without --data)",
    )
    p.add_argument(
        "--max-reaches",
        type=positive_int,
        default=240,
        help="fewer reaches per class where a scene has many classes (without --data)",
    )


def _datasets(args: argparse.Namespace) -> list[tuple[str, Any, dict[str, Any]]]:
    """(label, dataset, provenance) of every dataset the report covers."""
    from human_models import LAYOUT_NAMES
    from human_models.layouts import get_layout
    from leaderboard.protocol.realism import synthesize_like, synthesize_scene

    spread = args.population_spread
    synth_meta = {"seed": args.seed, "population_spread": spread}
    if args.dataset is not None:
        from human_models.datasets import load_dataset

        if args.data is not None:
            raise ValueError("give --data FILE or --dataset NAME, not both")
        rec = load_dataset(args.dataset)  # its pinned SHA-256 checked before it is read
        synth = synthesize_like(rec, sensor=args.sensor, seed=args.seed, population_spread=spread)
        return [("synthesized", synth, synth_meta), ("recorded", rec, {"dataset": args.dataset})]
    if args.data is not None:
        from human_models.recorded import load_recorded

        if args.layout is not None and len(args.layout) != 1:
            raise ValueError(f"--data takes one --layout (the file's), got {args.layout}")
        layout = args.layout[0] if args.layout else None
        name = None if layout else args.data.stem  # a fitted layout is named after the file
        rec = load_recorded(
            args.data, layout=layout, format=args.format, units=args.units, name=name
        )
        synth = synthesize_like(rec, sensor=args.sensor, seed=args.seed, population_spread=spread)
        return [("synthesized", synth, synth_meta), ("recorded", rec, {"file": str(args.data)})]
    import sys

    from tqdm import tqdm

    out = []
    names = list(args.layout or LAYOUT_NAMES)
    bar = tqdm(names, desc="synthesizing", unit="scene", file=sys.stderr, disable=args.no_progress)
    for name in bar:
        layout = get_layout(name)
        classes = layout.n_targets * (1 if layout.free_start else layout.n_starts)
        n = max(1, min(args.n_per_class, args.max_reaches // classes))
        ds = synthesize_scene(
            layout,
            n_per_class=n,
            subjects=args.subjects,
            sensor=args.sensor,
            seed=args.seed,
            population_spread=spread,
        )
        out.append(("synthesized", ds, {**synth_meta, "n_per_class": n}))
    return out


def run_realism(args: argparse.Namespace) -> int:
    """``reach-envs realism``: print the tables and write the figure, tables and JSON."""
    from leaderboard.protocol.realism import DEFAULT_PREDICTORS, check_predictors, report_dataset
    from leaderboard.publish.realism_plot import format_report, write_report

    if args.folds < 2:
        raise ValueError(f"--folds must be >= 2, got {args.folds}")
    predictors = check_predictors(
        DEFAULT_PREDICTORS if args.predictors is None else args.predictors
    )
    reports = [
        report_dataset(
            label,
            ds,
            predictors,
            folds=args.folds,
            seed=args.seed,
            n_boot=args.n_boot,
            progress=not args.no_progress,
            meta=meta,
        )
        for label, ds, meta in _datasets(args)
    ]
    print(format_report(reports))
    for r in reports:
        for d in r.drops:
            if d.error:
                print(f"warning: {d.predictor} on {r.label} {r.layout}: {d.error}")
    for kind, path in write_report(reports, args.out, args.figure).items():
        print(f"wrote {kind}: {path}")
    return 0
