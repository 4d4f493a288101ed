"""``reach-envs fetch``: download a public recorded dataset, checksum-verified
(`human_models.datasets`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from leaderboard.cli import names
from leaderboard.cli.common import add_command


def add_commands(commands: Any) -> None:
    """Add ``fetch`` to the ``reach-envs`` subcommands `commands`."""
    f = add_command(
        commands,
        "fetch",
        run_fetch,
        "download a public recorded dataset to $REACH_ENVS_DATA "
        "(default ~/.cache/reach-envs), SHA-256 verified",
    )
    f.add_argument(
        "name",
        choices=names.DATASETS,
        metavar="NAME",
        help="the dataset, one of %(choices)s (cards: docs/datasets.md)",
    )
    f.add_argument(
        "--from",
        dest="source",
        type=Path,
        default=None,
        metavar="PATH",
        help="a file downloaded by hand: verified and copied, no network",
    )
    f.add_argument(
        "--summary",
        action="store_true",
        help="convert the file and print its reaches, targets and subjects",
    )


def run_fetch(args: argparse.Namespace) -> int:
    """``reach-envs fetch``: the verified file's path, its licence status and (``--summary``)
    what the converted dataset holds."""
    from human_models.datasets import dataset_path, fetch, get_entry, load_dataset

    entry = get_entry(args.name)
    folders = [dataset_path(args.name).parent, dataset_path(args.name).parents[1]]
    made = [f for f in folders if not f.exists()]  # data/<name>/, data/
    try:
        path = fetch(args.name, source=args.source)
    except BaseException:
        for folder in made:  # a failed fetch leaves no empty folder it made
            if folder.is_dir() and not any(folder.iterdir()):
                folder.rmdir()
        raise
    print(f"{args.name}: {path} (SHA-256 {entry.sha256[:12]}... verified)")
    print(f"licence: {entry.card.licence}")
    if args.summary:
        from human_models.datasets.summary import summary_text

        print(summary_text(load_dataset(args.name)))
    return 0
