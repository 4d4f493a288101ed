"""PopNet on new people: early accuracy, NLL, Brier and ECE on the standard suite's tasks.

    python scripts/popnet_eval.py [--checkpoint PATH] [--seeds 0] [--tasks ...]
        [--baselines constant_velocity] [--train-on-task KEY=VALUE ...]

Every task of the standard suite (`leaderboard.protocol.suites.STANDARD`) is prepared as the
leaderboard does (`leaderboard.protocol.data.prepare_task`, public seeds); the population-trained
network (the shipped one, or `--checkpoint`) is calibrated on the task's fitted part (weights
frozen) and streamed the test reaches of the people held out whole. The table gives early accuracy
(mean correctness at 20/40/60/80 % of the reach), NLL and Brier (per frame, mean over reaches) and
the ECE of the top probability, with the temperature T and the same before calibration (T = 1).
`--baselines` adds built-in predictors fitted on the task (default configs); `--train-on-task` adds
a PopNet trained on the task's own fitted reaches with these options (e.g. head=fixed).
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from baselines.base import Predictor
from baselines.popnet import PopNet, shipped_path
from baselines.registry import make
from leaderboard.protocol.data import TaskData, prepare_task
from leaderboard.protocol.offline import evaluate_offline
from leaderboard.protocol.realism import early_accuracy
from leaderboard.protocol.suites import STANDARD, Task


def _row(pred: Predictor, data: TaskData, max_reaches: int | None) -> dict[str, float]:
    idx = np.flatnonzero(data.primary)
    if max_reaches is not None and len(idx) > max_reaches:
        idx = np.sort(np.random.default_rng(0).choice(idx, max_reaches, replace=False))
    priors = None if data.priors is None else [data.priors[i] for i in idx]
    res = evaluate_offline(pred, data.test.subset(idx), priors=priors)
    rel = res.reliability()
    return {
        "early": float(early_accuracy(res).mean()),
        "nll": float(res.nll.mean()),
        "brier": float(res.brier.mean()),
        "ece": float("nan") if rel is None else 100.0 * rel.ece,
        "median_ms": float(np.median(res.update_ms)),
    }


def pretrained(path: Path, *, calibrate: bool) -> Callable[[TaskData], Predictor]:
    """A factory: the network at `path`, its temperature fitted on the task's fitted part
    (`calibrate`) or 1."""

    def build(data: TaskData) -> Predictor:
        pred = PopNet.load(path)
        if calibrate:
            pred.calibrate(data.train)
        else:
            pred.temperature = 1.0
        return pred

    return build


def on_task(**options: object) -> Callable[[TaskData], Predictor]:
    """A factory: a PopNet trained on the task's fitted part with `options`."""
    return lambda data: make("popnet", weights="train", **options).fit(data.train)


def builtin(name: str) -> Callable[[TaskData], Predictor]:
    """A factory: built-in `name` (default config, the task's options) fitted on the task."""

    def build(data: TaskData, _name: str = name) -> Predictor:
        return make(_name).fit(data.train)

    return build


def evaluate(
    factories: dict[str, Callable[[TaskData], Predictor]],
    tasks: Sequence[Task],
    seeds: Sequence[int],
    max_reaches: int | None = None,
) -> dict[str, dict[str, dict[str, float]]]:
    """row name -> task name -> the measures (mean over `seeds`), plus ``"mean"`` over tasks;
    at most `max_reaches` test reaches per task and seed (a seeded subsample)."""
    out: dict[str, dict[str, dict[str, float]]] = {name: {} for name in factories}
    for task in tasks:
        for seed in seeds:
            data = prepare_task(task, seed)
            for name, build in factories.items():
                t0 = time.perf_counter()
                pred = build(data)
                row = {**_row(pred, data, max_reaches), "fit_s": time.perf_counter() - t0}
                if isinstance(pred, PopNet):
                    row["T"] = pred.temperature
                acc = out[name].setdefault(task.name, {})
                for k, v in row.items():
                    acc[k] = acc.get(k, 0.0) + v / len(seeds)
    for rows in out.values():
        keys = next(iter(rows.values())).keys()
        rows["mean"] = {k: float(np.mean([r[k] for r in rows.values()])) for k in keys}
    return out


def print_table(results: dict[str, dict[str, dict[str, float]]]) -> None:
    """Markdown: one row per (row name, task)."""
    print("| predictor | task | early acc. % | NLL | Brier | ECE % | T |")
    print("|---|---|---|---|---|---|---|")
    for name, rows in results.items():
        for task, r in rows.items():
            t = f"{r['T']:.2f}" if "T" in r else "–"
            print(
                f"| {name} | {task} | {r['early']:.1f} | {r['nll']:.3f} | {r['brier']:.3f} | "
                f"{r['ece']:.1f} | {t} |"
            )


def main(argv: Sequence[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--checkpoint",
        type=Path,
        action="append",
        default=None,
        help="pretrained PopNet file(s) (default: the shipped one)",
    )
    ap.add_argument("--seeds", type=int, nargs="+", default=[0], help="public task seeds")
    ap.add_argument("--tasks", nargs="+", default=None, help="standard-suite task names")
    ap.add_argument("--baselines", nargs="*", default=["constant_velocity"])
    ap.add_argument("--uncalibrated", action="store_true", help="also rows with T = 1")
    ap.add_argument("--max-reaches", type=int, default=None, help="test reaches per task")
    ap.add_argument("--json", type=Path, default=None, help="write the results here")
    args = ap.parse_args(argv)
    import torch

    torch.set_num_threads(1)
    tasks = [t for t in STANDARD.tasks if args.tasks is None or t.name in args.tasks]
    factories: dict[str, Callable[[TaskData], Predictor]] = {}
    for path in args.checkpoint or [shipped_path()]:
        tag = f"popnet:{path.parent.name}/{path.stem}"
        factories[tag] = pretrained(path, calibrate=True)
        if args.uncalibrated:
            factories[f"{tag} T=1"] = pretrained(path, calibrate=False)
    for name in args.baselines:
        factories[name] = builtin(name)
    results = evaluate(factories, tasks, args.seeds, args.max_reaches)
    print_table(results)
    if args.json is not None:
        from human_models.fileio import atomic_write

        atomic_write(args.json, json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
