"""The ``reach-envs`` command: synthesize reaches, draw and render the scenes, train predictors
and RL policies (`leaderboard.cli.rl`), record Minari datasets (`leaderboard.cli.record`), and
run the main job (the quick leaderboard)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from leaderboard.cli import datasets, realism, record, rl, twin
from leaderboard.cli.common import (
    LAYOUT_CHOICES,
    SENSOR_CHOICES,
    add_command,
    make_parser,
    parse_key_value,
    positive_int,
    run,
)


def _cmd_main(args: argparse.Namespace) -> int:
    from leaderboard.cli.board import main as board

    return board(["run", "--suite", "quick", "--workers", str(args.workers)])


def _cmd_synth_figure(args: argparse.Namespace) -> int:
    from leaderboard.publish.scenes_figure import plot_layouts, synthesize_all

    results = synthesize_all(n_per_class=args.n_per_class, seed=args.seed)
    for name, (ds, seconds) in results.items():
        print(f"{name:10s} {len(ds):5d} reaches  {seconds * 1000:8.1f} ms")
    path = plot_layouts({k: v[0] for k, v in results.items()}, args.out)
    print(f"wrote {path}")
    return 0


def _cmd_synth(args: argparse.Namespace) -> int:
    from human_models.synthesis import synthesize

    ds = synthesize(
        args.layout,
        n_per_class=args.n_per_class,
        subjects=args.subjects,
        sensor=args.sensor,
        seed=args.seed,
    )
    path = ds.save(args.out)
    print(f"wrote {len(ds)} reaches of {args.layout!r} to {path}")
    return 0


def _cmd_render(args: argparse.Namespace) -> int:
    from reach_envs.render import render_episode, render_policy

    if args.run is None:
        if args.env_id is None:
            raise ValueError("name the env (ENV_ID) or a trained run folder (--run RUN)")
        path = render_episode(
            args.env_id, args.out, seed=args.seed, policy=args.policy or "oracle", fps=args.fps
        )
        print(f"wrote {path}")
        return 0
    if args.policy is not None:
        raise ValueError("--run shows the run's trained policy: leave --policy out")
    from baselines.minari_record import run_policy

    stack, policy, run = run_policy(args.run, render_mode="rgb_array")
    try:
        if args.env_id not in (None, run["env_id"]):
            raise ValueError(f"the run folder was trained on {run['env_id']}, not {args.env_id}")
        path = render_policy(stack, policy, args.out, seed=args.seed, fps=args.fps)
    finally:
        stack.close()
    print(f"wrote {path}")
    return 0


def _cmd_scene_frames(args: argparse.Namespace) -> int:
    from reach_envs.render import write_scene_frames

    for path in write_scene_frames(args.out_dir):
        print(f"wrote {path}")
    return 0


def _cmd_train_predictor(args: argparse.Namespace) -> int:
    import dataclasses
    import json
    import time

    import baselines
    from human_models import get_layout
    from human_models.fileio import atomic_write
    from human_models.synthesis import synthesize

    if args.name not in baselines.available():
        raise ValueError(f"unknown predictor {args.name!r}; available: {baselines.available()}")
    fields = {f.name for f in dataclasses.fields(baselines.get(args.name).config_cls)}
    config = dict(args.set or [])
    if hasattr(baselines.get(args.name), "pretrain"):
        return _pretrain(args, config)
    layout = get_layout(args.layout)
    if args.epochs is not None:
        key = next((k for k in ("epochs", "irl_iterations") if k in fields), None)
        if key is None:
            raise ValueError(f"{args.name!r} has no epochs option (it is not trained by epochs)")
        config[key] = args.epochs
    if "seed" in fields:
        config.setdefault("seed", args.seed)
    predictor = baselines.make(args.name, **config)
    sensor = args.sensor or layout.default_sensor
    data = synthesize(
        layout, n_per_class=args.n_per_class, subjects=args.subjects, sensor=sensor, seed=args.seed
    )
    print(f"training {args.name!r} on {len(data)} synthesized {layout.name!r} reaches ({sensor})")
    t0 = time.perf_counter()
    predictor.fit(data)
    seconds = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    path = predictor.save(args.out / "predictor.npz")
    record = {
        "predictor": args.name,
        "config": predictor.config.to_dict(),
        "layout": layout.name,
        "data": data.meta,
        "fit_seconds": seconds,
    }
    atomic_write(args.out / "train.json", json.dumps(record, indent=2))
    print(f"fitted in {seconds:.1f} s; wrote {path}")
    return 0


def _pretrain(args: argparse.Namespace, config: dict) -> int:
    """A predictor trained across scenes by its `pretrain` classmethod (its own synthesized
    populations; ``--layout all`` or one layout), written to ``OUT/NAME_default.npz`` (``all``)
    or ``OUT/NAME_LAYOUT.npz``."""
    import time

    import baselines
    from human_models import get_layout

    pretrain = getattr(baselines.get(args.name), "pretrain", None)
    if not callable(pretrain):
        raise ValueError(
            f"{args.name!r} cannot be pretrained; the predictors that can: {_pretrainable()}"
        )
    layouts = None if args.layout == "all" else [get_layout(args.layout).name]
    if args.epochs is not None:
        raise ValueError(f"{args.name!r} trains by steps: pass --set steps=N, not --epochs")
    print(f"pretraining {args.name!r} on synthesized populations of {args.layout!r}")
    t0 = time.perf_counter()
    predictor = pretrain(layouts=layouts, seed=args.seed, **{"progress": True, **config})
    seconds = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    tag = "default" if layouts is None else layouts[0]
    path = predictor.save(args.out / f"{args.name}_{tag}.npz")
    print(f"trained in {seconds:.1f} s; wrote {path}")
    return 0


def _pretrainable() -> list[str]:
    """The predictors with a `pretrain` classmethod (imports every predictor's module)."""
    import baselines

    return [n for n in baselines.available() if hasattr(baselines.get(n), "pretrain")]


def build_parser() -> argparse.ArgumentParser:
    """The ``reach-envs`` parser (imports none of the commands' modules)."""
    p, commands = make_parser("reach-envs", __doc__)
    m = add_command(
        commands, "main", _cmd_main, "the main job: the quick leaderboard of every baseline"
    )
    m.add_argument("--workers", type=positive_int, default=2, help="tasks scored in parallel")

    _add_synthesis_commands(commands)
    _add_scene_commands(commands)
    _add_train_predictor_command(commands)
    rl.add_commands(commands)
    realism.add_commands(commands)
    datasets.add_commands(commands)
    record.add_commands(commands)
    twin.add_commands(commands)
    return p


def _add_synthesis_commands(commands: Any) -> None:
    """``reach-envs synth-figure`` and ``reach-envs synth``."""
    f = add_command(
        commands,
        "synth-figure",
        _cmd_synth_figure,
        "synthesize every layout and draw the hand paths",
    )
    f.add_argument("--out", type=Path, default=Path("out/layouts.png"), help="figure path")
    f.add_argument("--n-per-class", type=int, default=5, help="reaches per target")
    f.add_argument("--seed", type=int, default=0, help="synthesis seed")

    s = add_command(
        commands, "synth", _cmd_synth, "synthesize one layout's reaches to a .npz dataset"
    )
    s.add_argument(
        "--layout", required=True, choices=LAYOUT_CHOICES, metavar="LAYOUT", help="layout name"
    )
    s.add_argument("--out", type=Path, required=True, help="dataset path (.npz)")
    _add_synthesis_arguments(s, sensor_help="sensor preset (default: none, clean motion)")


def _add_scene_commands(commands: Any) -> None:
    """``reach-envs render`` and ``reach-envs scene-frames``."""
    r = add_command(commands, "render", _cmd_render, "write an animation (GIF) of one episode")
    r.add_argument(
        "env_id",
        nargs="?",
        choices=record.ENV_CHOICES,
        metavar="ENV_ID",
        default=None,
        help="env id (with --run: the run's)",
    )
    r.add_argument("--out", type=Path, default=Path("episode.gif"), help="GIF path")
    r.add_argument("--seed", type=int, default=0, help="env seed")
    r.add_argument(
        "--policy",
        choices=record.SCRIPTED_CHOICES,
        metavar="POLICY",
        default=None,
        help="a scripted policy (default: oracle)",
    )
    r.add_argument(
        "--run",
        type=Path,
        default=None,
        help="a run folder of `reach-envs train`: show its trained policy",
    )
    r.add_argument(
        "--fps", type=float, default=None, help="GIF frame rate (default: ~15 per simulated second)"
    )

    sf = add_command(
        commands, "scene-frames", _cmd_scene_frames, "write one PNG frame of every scene"
    )
    sf.add_argument("--out-dir", type=Path, default=Path("docs/scenes"), help="output folder")


def _add_train_predictor_command(commands: Any) -> None:
    """``reach-envs train-predictor``."""
    tp = add_command(
        commands, "train-predictor", _cmd_train_predictor, "train a predictor on a layout's reaches"
    )
    tp.add_argument("name", help="a registered predictor (baselines.available())")
    tp.add_argument(
        "--layout", required=True, help="layout name ('all': across scenes, for popnet)"
    )
    tp.add_argument("--out", type=Path, required=True, help="folder for the checkpoint")
    tp.add_argument(
        "--epochs",
        type=int,
        default=None,
        help="training epochs or iterations (default: the config's)",
    )
    _add_synthesis_arguments(tp, sensor_help="sensor preset (default: the layout's)")
    tp.add_argument(
        "--set",
        action="append",
        type=parse_key_value,
        metavar="KEY=VALUE",
        help="a config option (JSON value), repeatable",
    )


def _add_synthesis_arguments(p: argparse.ArgumentParser, sensor_help: str) -> None:
    """The synthesized data's options (`human_models.synthesis.synthesize`)."""
    p.add_argument("--n-per-class", type=int, default=20, help="reaches per motion class")
    p.add_argument("--subjects", type=int, default=4, help="synthetic subjects")
    p.add_argument(
        "--sensor", default=None, choices=SENSOR_CHOICES, metavar="SENSOR", help=sensor_help
    )
    p.add_argument("--seed", type=int, default=0, help="synthesis seed")


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``reach-envs`` with `argv` (default: the command line); returns the exit status."""
    return run(build_parser(), argv)
