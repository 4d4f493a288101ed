"""``reach-envs train`` and ``reach-envs evaluate``: RL robot policies (`baselines.rl`)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from leaderboard.cli import names
from leaderboard.cli.common import add_command, parse_key_value


def add_commands(commands: Any) -> None:
    """Add ``train`` and ``evaluate`` to the ``reach-envs`` subcommands `commands`."""
    t = add_command(
        commands, "train", run_train, "train an SB3 robot policy (run folder: model, config, logs)"
    )
    _train_arguments(t)
    e = add_command(
        commands,
        "evaluate",
        run_evaluate,
        "score a run folder against threshold rules and the oracle",
    )
    e.add_argument("run_dir", type=Path, help="a run folder written by `reach-envs train`")
    e.add_argument("--episodes", type=int, default=500, help="test episodes")
    e.add_argument("--seed", type=int, default=0, help="test-seed block and bootstrap seed")
    e.add_argument("--tune-episodes", type=int, default=100, help="threshold-tuning episodes")
    e.add_argument("--no-progress", action="store_true", help="no progress bar")
    e.add_argument(
        "--allow-time-limit-change",
        action="store_true",
        help="score a run trained before its scene's registered TimeLimit changed "
        "(recorded as spec_change; any other change still refuses)",
    )
    add_backend_arguments(e, "seeds scored in parallel (a seeds folder)")


def add_backend_arguments(p: argparse.ArgumentParser, workers_help: str) -> None:
    """``--backend``, ``--address`` and ``--workers`` (`leaderboard.execution.executors`)."""
    from leaderboard.cli.common import positive_int

    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local process pool, or Ray tasks (the reach-envs[ray] extra)",
    )
    p.add_argument(
        "--address",
        default=None,
        help="Ray cluster to join ('auto', host:port; default $RAY_ADDRESS, else a "
        "new local instance)",
    )
    p.add_argument("--workers", type=positive_int, default=1, help=workers_help)


def _train_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``reach-envs train`` (see `baselines.rl.train`)."""
    p.add_argument("--env", required=True, help="env id, e.g. ReachEnvs/Handover-v0")
    p.add_argument(
        "--algo",
        default="ppo",
        choices=names.DISCRETE_ALGOS,
        metavar="ALGO",
        help="SB3 algorithm, one of %(choices)s",
    )
    p.add_argument(
        "--predictor",
        default="pft",
        help="registered predictor name, 'none', or a `reach-envs train-predictor` "
        "folder / .npz checkpoint fitted on the scene's layout",
    )
    p.add_argument("--steps", type=int, default=200_000, help="total env steps")
    p.add_argument("--out", type=Path, required=True, help="run folder")
    p.add_argument("--n-envs", type=int, default=1, help="parallel envs (processes)")
    p.add_argument("--seed", type=int, default=0, help="algorithm and training-env seed")
    p.add_argument(
        "--seeds",
        type=int,
        nargs="+",
        default=None,
        metavar="SEED",
        help="train one run per seed into OUT/seed_<s>/ (a seeds folder)",
    )
    p.add_argument("--eval-freq", type=int, default=10_000, help="env steps between evaluations")
    p.add_argument(
        "--checkpoint-freq", type=int, default=50_000, help="env steps between checkpoints"
    )
    p.add_argument(
        "--predictor-n-per-class",
        type=int,
        default=10,
        help="synthesized training reaches per target for the predictor",
    )
    p.add_argument(
        "--max-wall-s", type=float, default=None, help="stop training after N s (default: no cap)"
    )
    p.add_argument("--action-repeat", type=int, default=1, help="env steps per decision")
    p.add_argument(
        "--actions",
        choices=names.ACTION_MODES,
        default="auto",
        metavar="ACTIONS",
        help="one of %(choices)s; targets: the env's wait/commit-to-k; top: wait/commit to the "
        "belief's top target; auto: top with a predictor, else targets",
    )
    p.add_argument(
        "--hp",
        type=parse_key_value,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="algorithm hyperparameter (JSON value), repeatable",
    )
    p.add_argument(
        "--env-kwarg",
        type=parse_key_value,
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="gym.make kwarg (JSON value), repeatable",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_backend_arguments(p, "seeds trained in parallel (local pool or a new Ray instance's CPUs)")


#: `baselines.rl.train` options passed on as parsed (same names).
_TRAIN_OPTIONS = (
    "algo",
    "predictor",
    "steps",
    "out",
    "n_envs",
    "seed",
    "predictor_n_per_class",
    "eval_freq",
    "checkpoint_freq",
    "max_wall_s",
    "action_repeat",
    "actions",
)


def run_train(args: argparse.Namespace) -> int:
    """``reach-envs train``: train and print the run folder (with ``--seeds``: one per seed, as
    jobs of the chosen backend)."""
    from baselines.rl import train

    options = {k: getattr(args, k) for k in _TRAIN_OPTIONS if k not in ("seed", "out")}
    options.update(env_kwargs=dict(args.env_kwarg) or None, hyperparams=dict(args.hp) or None)
    if args.seeds is None:
        if args.backend != "local" or args.address is not None:
            raise ValueError("--backend ray trains several seeds: give them with --seeds")
        run = train(
            args.env, seed=args.seed, out=args.out, progress_bar=not args.no_progress, **options
        )
        print(f"wrote {run}")
        return 0
    from baselines.rl.checks import check_hyperparams
    from baselines.rl.seeds import train_one_seed, write_seeds_manifest

    check_hyperparams(args.algo, options["hyperparams"])  # before the seeds folder is made
    options["predictor"] = str(options["predictor"])
    write_seeds_manifest(args.out, args.env, args.seeds, options)
    jobs = [(train_one_seed, (args.env, s, str(args.out), options)) for s in args.seeds]
    cpus = float(args.n_envs)
    for run in _run_jobs(args, jobs, cpus, "seeds", not args.no_progress):
        print(f"wrote {run}")
    return 0


def _run_jobs(
    args: argparse.Namespace,
    jobs: list,
    num_cpus: float = 1.0,
    unit: str = "jobs",
    progress: bool = True,
    sizes: list[int] | None = None,
) -> list[Any]:
    """Run ``(function, args)`` `jobs` on ``args.backend`` (`leaderboard.execution.executors`) with
    a progress bar; their results in order; the first job that raised is raised. With `sizes`
    (each job's work in `unit`s) the bar counts those, so its ETA weighs a long job as long."""
    import sys

    from tqdm import tqdm

    from leaderboard.execution.executors import Job, make_executor

    ex = make_executor(args.backend, workers=args.workers, address=args.address)
    todo = [Job(str(i), fn, a, num_cpus=num_cpus) for i, (fn, a) in enumerate(jobs)]
    size = dict(zip((j.key for j in todo), sizes or [1] * len(todo), strict=True))
    out: dict[str, Any] = {}
    try:
        total = sum(size.values())
        with tqdm(total=total, unit=unit, file=sys.stderr, disable=not progress) as bar:
            for job, result in ex.run(todo):
                if isinstance(result, BaseException):
                    raise result
                out[job.key] = result
                bar.update(size[job.key])
    finally:
        ex.close()
    return [out[j.key] for j in todo]


def run_evaluate(args: argparse.Namespace) -> int:
    """``reach-envs evaluate``: print the summary table (the policy's weights only are loaded:
    a run folder is code, see `baselines.rl.runs`)."""
    import sys

    from baselines.rl import evaluate, format_summary

    print(
        f"note: a run folder is code ({args.run_dir}/model.zip unpickles when SB3 loads it); "
        "evaluate rebuilds the model from config.json and loads only its weights "
        "(policy.pth, torch weights_only); never load the full model of a folder you do not trust",
        file=sys.stderr,
    )

    from baselines.rl.seeds import evaluate_seeds, format_seeds_summary, read_seeds_manifest

    if read_seeds_manifest(args.run_dir) is not None:
        s = evaluate_seeds(
            args.run_dir,
            episodes=args.episodes,
            seed=args.seed,
            tune_episodes=args.tune_episodes,
            allow_time_limit_change=args.allow_time_limit_change,
            run_jobs=lambda jobs: _run_jobs(
                args,
                list(jobs),
                unit="episode",
                progress=not args.no_progress,
                sizes=[_episodes_of(fn, a) for fn, a in jobs],
            ),
        )
        print(format_seeds_summary(s))
        return 0
    s = evaluate(
        args.run_dir,
        episodes=args.episodes,
        seed=args.seed,
        tune_episodes=args.tune_episodes,
        allow_time_limit_change=args.allow_time_limit_change,
        progress=not args.no_progress,
    )
    print(format_summary(s))
    return 0


def _episodes_of(fn: Any, job_args: tuple[Any, ...]) -> int:
    """The episodes a job of `baselines.rl.seeds.evaluate_seeds` plays: a seed's policy rows
    (argmax and sampled: 2 × episodes), or the baselines (with a predictor the threshold grid
    × tune episodes and the rule's episodes; the oracle's episodes)."""
    from baselines.rl.evaluate import MIN_FRACTIONS, THRESHOLDS
    from baselines.rl.runs import read_run_config

    episodes = int(job_args[1])
    if fn.__name__ != "baselines_of":
        return 2 * episodes
    if read_run_config(job_args[0])["predictor"]["checkpoint"] is None:
        return episodes
    return len(THRESHOLDS) * len(MIN_FRACTIONS) * int(job_args[3]) + 2 * episodes
