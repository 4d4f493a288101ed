"""``reach-envs record-dataset``: a robot policy's episodes as a Minari dataset
(`baselines.minari_record`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from leaderboard.cli import names
from leaderboard.cli.common import (
    PREDICTOR_CHOICES,
    add_command,
    parse_key_value,
    positive_int,
)

#: The env ids (`reach_envs.ENV_IDS`), as option choices.
ENV_CHOICES = names.ENV_IDS
#: The scripted policies (`reach_envs.policies.SCRIPTED_POLICIES`), as option choices.
SCRIPTED_CHOICES = names.SCRIPTED_POLICIES


def add_commands(commands: Any) -> None:
    """Add ``record-dataset`` to the ``reach-envs`` subcommands `commands`."""
    r = add_command(
        commands,
        "record-dataset",
        run_record,
        "record a robot policy's episodes as a Minari dataset",
    )
    r.add_argument(
        "--env",
        choices=ENV_CHOICES,
        metavar="ID",
        default=None,
        help="env id (with --run: the run's)",
    )
    r.add_argument(
        "--policy",
        choices=names.RECORD_POLICIES,
        metavar="POLICY",
        default=None,
        help="the robot policy (default: run with --run)",
    )
    r.add_argument(
        "--predictor",
        choices=PREDICTOR_CHOICES,
        metavar="NAME",
        default=None,
        help="--policy threshold: a registered predictor, fitted on synthesized "
        "reaches of the env's layout and sensor",
    )
    r.add_argument(
        "--checkpoint",
        type=Path,
        default=None,
        metavar="NPZ",
        help="--policy threshold: a fitted predictor (train-predictor's)",
    )
    r.add_argument(
        "--threshold", type=float, default=0.8, help="--policy threshold: top probability to commit"
    )
    r.add_argument(
        "--fit-n-per-class",
        type=positive_int,
        default=10,
        help="--policy threshold: synthesized reaches per class to fit on",
    )
    r.add_argument(
        "--run",
        type=Path,
        default=None,
        help="a run folder of `reach-envs train` (its policy acts)",
    )
    r.add_argument("--episodes", type=positive_int, required=True, help="episodes to record")
    r.add_argument(
        "--out",
        required=True,
        metavar="NAME",
        help="Minari dataset id, (namespace/)name-vN, stored under "
        "$MINARI_DATASETS_PATH or ~/.minari/datasets",
    )
    r.add_argument("--seed", type=int, default=0, help="env seed of the first episode")
    r.add_argument(
        "--env-kwarg",
        type=parse_key_value,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="gym.make kwarg (JSON value), repeatable",
    )
    r.add_argument("--no-infos", action="store_true", help="leave the env's infos out")
    r.add_argument("--author", default=None, help="the dataset's author")
    r.add_argument("--description", default=None, help="the dataset's description")
    r.add_argument("--no-progress", action="store_true", help="no progress bar")


def run_record(args: argparse.Namespace) -> int:
    """Run ``record-dataset``; without Minari, say how to install it (exit status 2)."""
    from baselines.minari_record import MinariMissingError, record_dataset

    policy = args.policy or ("run" if args.run is not None else None)
    if policy is None:
        raise ValueError("choose a robot policy: --policy NAME or --run RUN")
    if args.run is not None and not args.run.is_dir():  # before Minari makes its folders
        raise ValueError(f"--run {str(args.run)!r}: no such run folder (`reach-envs train`)")
    try:
        ds = record_dataset(
            policy,
            args.episodes,
            args.out,
            args.env,
            dict(args.env_kwarg),
            seed=args.seed,
            predictor=args.predictor,
            checkpoint=args.checkpoint,
            threshold=args.threshold,
            fit_n_per_class=args.fit_n_per_class,
            run_dir=args.run,
            record_infos=not args.no_infos,
            author=args.author,
            description=args.description,
            progress=not args.no_progress,
        )
    except MinariMissingError as exc:
        print(f"reach-envs record-dataset: error: {exc}", file=sys.stderr)
        return 2
    meta = ds.storage.metadata
    print(
        f"wrote the Minari dataset {meta['dataset_id']!r}: {ds.total_episodes} episodes, "
        f"{ds.total_steps} steps, policy {meta['algorithm_name']} ({ds.storage.data_path})"
    )
    return 0
