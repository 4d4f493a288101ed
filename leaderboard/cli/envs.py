"""The `reach-envs` command. Lives in `leaderboard` because it is the one package allowed to
import all the others (DESIGN.md: dependencies point one way)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path


def _cmd_synth_figure(args: argparse.Namespace) -> int:
    from leaderboard.scenes_figure import plot_layouts, synthesize_all

    results = synthesize_all(n_per_class=args.n_per_class, seed=args.seed)
    for name, (ds, seconds) in results.items():
        print(f"{name:10s} {len(ds):5d} reaches  {seconds * 1000:8.1f} ms")
    path = plot_layouts({k: v[0] for k, v in results.items()}, args.out)
    print(f"wrote {path}")
    return 0


def _cmd_main(args: argparse.Namespace) -> int:
    from leaderboard.board_cli import main as board

    return board(["run", "--suite", "quick", "--workers", str(args.workers)])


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
    from reach_envs.render import render_episode

    path = render_episode(args.env_id, args.out, seed=args.seed, policy=args.policy, fps=args.fps)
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
    from human_models.synthesis import synthesize

    layout = get_layout(args.layout)
    if args.name not in baselines.available():
        raise ValueError(f"unknown predictor {args.name!r}; available: {baselines.available()}")
    fields = {f.name for f in dataclasses.fields(baselines.registry()[args.name].config_cls)}
    config = dict(args.set or [])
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
    (args.out / "train.json").write_text(json.dumps(record, indent=2))
    print(f"fitted in {seconds:.1f} s; wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from baselines import rl  # light: SB3 and torch load inside its functions

    p = argparse.ArgumentParser(prog="reach-envs", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    m = sub.add_parser("main", help="the main job: the quick leaderboard of every baseline")
    m.add_argument("--workers", type=int, default=2)
    m.set_defaults(func=_cmd_main)

    f = sub.add_parser("synth-figure", help="synthesize every layout and draw the hand paths")
    f.add_argument("--out", type=Path, default=Path("out/layouts.png"))
    f.add_argument("--n-per-class", type=int, default=5)
    f.add_argument("--seed", type=int, default=0)
    f.set_defaults(func=_cmd_synth_figure)

    s = sub.add_parser("synth", help="synthesize one layout's reaches to a .npz dataset")
    s.add_argument("--layout", required=True)
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--n-per-class", type=int, default=20)
    s.add_argument("--subjects", type=int, default=4)
    s.add_argument("--sensor", default=None)
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=_cmd_synth)

    r = sub.add_parser("render", help="write an animation (GIF) of one episode")
    r.add_argument("env_id", help="e.g. ReachEnvs/Handover-v0")
    r.add_argument("--out", type=Path, default=Path("episode.gif"))
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--policy", default="oracle", help="oracle, wait or random")
    r.add_argument("--fps", type=float, default=None)
    r.set_defaults(func=_cmd_render)

    sf = sub.add_parser("scene-frames", help="write one PNG frame of every scene")
    sf.add_argument("--out-dir", type=Path, default=Path("docs/scenes"))
    sf.set_defaults(func=_cmd_scene_frames)

    tp = sub.add_parser("train-predictor", help="train a predictor on a layout's reaches")
    tp.add_argument("name", help="a registered predictor (baselines.available())")
    tp.add_argument("--layout", required=True)
    tp.add_argument("--out", type=Path, required=True, help="folder for the checkpoint")
    tp.add_argument("--epochs", type=int, default=None)
    tp.add_argument("--n-per-class", type=int, default=20)
    tp.add_argument("--subjects", type=int, default=4)
    tp.add_argument("--sensor", default=None, help="default: the layout's sensor")
    tp.add_argument("--seed", type=int, default=0)
    tp.add_argument(
        "--set",
        action="append",
        type=rl.parse_key_value,
        metavar="KEY=VALUE",
        help="a config option (JSON value)",
    )
    tp.set_defaults(func=_cmd_train_predictor)

    t = sub.add_parser("train", help="train an SB3 robot policy (run folder: model, config, logs)")
    rl.add_train_arguments(t)
    t.set_defaults(func=rl.run_train)
    e = sub.add_parser("evaluate", help="score a run folder against threshold rules and the oracle")
    rl.add_evaluate_arguments(e)
    e.set_defaults(func=rl.run_evaluate)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except ValueError as exc:
        print(f"reach-envs {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
