"""What each ingredient of `inverse_planning` buys, on the standard suite's new people.

    python scripts/inverse_planning_ablation.py [--tasks pft_1axis ...] [--seed 0]

For every task of the standard suite (its first seed unless ``--seed``) the predictor is fitted
on the task's fitted part, exactly as the leaderboard prepares it (`leaderboard.protocol.data`), and
streamed the test reaches of the people held out of training. Each row removes one
ingredient: the minimum-jerk cost-to-go (→ Dragan & Srinivasa's path length, which ignores the
velocity), the Kalman filter (→ finite differences of raw frames), the fitted rationality and
time price (→ fixed defaults), the task prior (→ none); `constant_velocity`, the strongest
reference, is the last row. Prints a Markdown table of early accuracy (%), NLL, Brier and ECE
per task and their mean over tasks.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable

import numpy as np
from tqdm import tqdm

import baselines
from baselines.base import Predictor
from leaderboard.protocol.data import TaskData, prepare_task
from leaderboard.protocol.offline import evaluate_offline
from leaderboard.protocol.realism import early_accuracy
from leaderboard.protocol.suites import STANDARD

#: row name -> (predictor factory, whether the task prior is passed)
VARIANTS: dict[str, tuple[Callable[[], Predictor], bool]] = {
    "inverse_planning (all)": (lambda: baselines.make("inverse_planning"), True),
    "path-length cost": (lambda: baselines.make("inverse_planning", cost="path_length"), True),
    "raw differences": (lambda: baselines.make("inverse_planning", filter="raw"), True),
    "fixed β, ρ, w_z": (lambda: baselines.make("inverse_planning", fit_params=False), True),
    "no task prior": (lambda: baselines.make("inverse_planning"), False),
    "constant_velocity": (lambda: baselines.make("constant_velocity"), True),
}


def score(make: Callable[[], Predictor], data: TaskData, use_prior: bool) -> list[float]:
    """[early accuracy %, NLL, Brier, ECE] on the new people's test reaches of `data`."""
    idx = np.flatnonzero(data.primary)
    priors = None if data.priors is None or not use_prior else [data.priors[i] for i in idx]
    pred = make().fit(data.train)
    res = evaluate_offline(pred, data.test.subset(idx), priors=priors)
    rel = res.reliability()
    ece = float("nan") if rel is None else 100.0 * rel.ece
    return [float(early_accuracy(res).mean()), float(res.nll.mean()), float(res.brier.mean()), ece]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=[t.name for t in STANDARD.tasks])
    ap.add_argument("--seed", type=int, default=None, help="task seed (default: its first)")
    args = ap.parse_args()
    tasks = [t for t in STANDARD.tasks if t.name in args.tasks]
    table = {name: [] for name in VARIANTS}
    for task in tqdm(tasks, desc="tasks"):
        data = prepare_task(task, task.seeds[0] if args.seed is None else args.seed)
        for name, (make, use_prior) in VARIANTS.items():
            table[name].append(score(make, data, use_prior))
    head = " | ".join(t.name for t in tasks)
    print(f"| variant | {head} | mean early % | mean NLL | mean Brier | mean ECE % |")
    print("|---" * (len(tasks) + 5) + "|")
    for name, rows in table.items():
        arr = np.array(rows)
        cells = " | ".join(f"{r[0]:.1f}" for r in rows)
        digits = (1, 2, 3, 1)
        means = " | ".join(f"{m:.{d}f}" for m, d in zip(arr.mean(axis=0), digits, strict=True))
        print(f"| {name} | {cells} | {means} |")


if __name__ == "__main__":
    main()
