"""``reach-envs fetch``: download a public recorded dataset, checksum-verified
(`human_models.datasets`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from leaderboard.cli.common import LazyChoices, add_command


def _names() -> tuple[str, ...]:
    from human_models.datasets import DATASETS

    return tuple(DATASETS)


def add_commands(commands: Any) -> None:
    """Add ``fetch`` to the ``reach-envs`` subcommands `commands`."""
    f = add_command(commands, "fetch", run_fetch,
                    "download a public recorded dataset to $REACH_ENVS_DATA "
                    "(default ~/.cache/reach-envs), SHA-256 verified")  # fmt: skip
    f.add_argument("name", choices=LazyChoices(_names), metavar="NAME",
                   help="the dataset, one of %(choices)s (cards: docs/datasets.md)")  # fmt: skip
    f.add_argument("--from", dest="source", type=Path, default=None, metavar="PATH",
                   help="a file downloaded by hand: verified and copied, no network")  # fmt: skip
    f.add_argument("--summary", action="store_true",
                   help="convert the file and print its reaches, targets and subjects")  # fmt: skip


def run_fetch(args: argparse.Namespace) -> int:
    """``reach-envs fetch``: the verified file's path, its licence status and (``--summary``)
    what the converted dataset holds."""
    from human_models.datasets import fetch, get_entry, load_dataset

    entry = get_entry(args.name)
    path = fetch(args.name, source=args.source)
    print(f"{args.name}: {path} (SHA-256 {entry.sha256[:12]}... verified)")
    print(f"licence: {entry.card.licence}")
    if args.summary:
        ds = load_dataset(args.name)
        lay = ds.layout
        names = ", ".join(lay.target_names[:8]) + (", ..." if lay.n_targets > 8 else "")
        print(
            f"{len(ds)} reaches, {lay.n_targets} targets ({names}), "
            f"subjects {list(ds.subjects)}, {lay.rate_hz:g} Hz"
        )
    return 0
