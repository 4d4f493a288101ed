"""HINT vs PFT on `hint_grid` with HINT's protocol (HINT paper, Sec. 3–4, Fig. 5).

Protocol: 4 synthesized reaches per target of the 16×11 grid (704 reaches, sensor ``depthcam30``,
the LED + depth camera of HINT Sec. 3); per target a training count n_k ∈ {0, 1, 2, 3, 4} drawn
uniformly (seeded), the first n_k of its reaches train and the rest test ("each target is
represented by zero to four trajectories in the training set, and the remaining of the four
collected trajectories are placed in the test set"). Targets with n_k = 0 are never seen in
training and are scored separately.

Metric: top-1 accuracy over the fraction of the reach by time, every test reach streamed frame by
frame through `Predictor.update` by `leaderboard.protocol.offline.evaluate_offline` (tie-aware: a
uniform belief scores 1/K), with 95 % bootstrap intervals over test reaches. PFT
(`baselines.make("pft")`) runs too unless ``--no-pft``. The paper reports a plateau near 80 % for
HINT against about 30 % for PFT.

People: the paper's one subject (Sec. 3: "The human subject was instructed ... in front of
him"), population ``hint`` of `human_models.population` (one man, spread 0) with 1 subject;
``--population NAME`` (a name of ``POPULATIONS`` or a spread) and ``--subjects N`` override
(``--population published --subjects 4``: the people of the runs before the paper presets).

Run (2 cores, one thread):

    python scripts/experiments_hint.py --seed 0

(what it gave, and the runs of the options, are in docs/results_hint.md)

writes ``docs/figures/hint_vs_pft.png`` and prints the curves and the per-update latency.
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from baselines.base import Predictor
from baselines.registry import make
from human_models import ReachDataset
from human_models.population import PAPER_SUBJECTS, Population, parse_population
from human_models.synthesis import synthesize
from leaderboard.protocol.offline import evaluate_offline

FRACTIONS = np.round(np.arange(0.05, 1.0001, 0.05), 2)
MAX_TRAIN_PER_TARGET = 4  # HINT Sec. 3: zero to four training reaches per target


@dataclass(frozen=True)
class HintProtocol:
    """One draw of HINT's protocol: the data, the split and which targets are unseen."""

    dataset: ReachDataset
    train: ReachDataset
    test: ReachDataset
    train_counts: np.ndarray  # (K,) training reaches per target
    unseen_targets: np.ndarray  # targets with no training reach


def hint_protocol(
    seed: int = 0,
    *,
    reaches_per_target: int = 4,
    population: Population | str = "hint",
    subjects: int = PAPER_SUBJECTS["hint"],
) -> HintProtocol:
    """Synthesize `hint_grid` (depthcam30) by `subjects` people of `population` and draw
    per-target training counts 0–4 (seeded)."""
    ds = synthesize(
        "hint_grid",
        n_per_class=reaches_per_target,
        subjects=subjects,
        sensor="depthcam30",
        seed=seed,
        population=population,
    )
    k = ds.layout.n_targets
    rng = np.random.default_rng([seed, 5])
    counts = rng.integers(0, min(MAX_TRAIN_PER_TARGET, reaches_per_target) + 1, size=k)
    train_idx, test_idx = [], []
    targets = ds.targets
    for t in range(k):
        idx = np.flatnonzero(targets == t)
        idx = idx[rng.permutation(idx.size)]
        train_idx += idx[: counts[t]].tolist()
        test_idx += idx[counts[t] :].tolist()
    return HintProtocol(
        dataset=ds,
        train=ds.subset(sorted(train_idx)),
        test=ds.subset(sorted(test_idx)),
        train_counts=counts,
        unseen_targets=np.flatnonzero(counts == 0),
    )


def accuracy_band(
    correct: np.ndarray, seed: int = 0, n_boot: int = 2000
) -> tuple[np.ndarray, np.ndarray]:
    """95 % percentile-bootstrap band of an accuracy curve: whole reaches (rows of `correct`,
    one column per fraction) are resampled jointly, so the band belongs to the curve (the
    scalar `human_models.stats.bootstrap_ci` gives one mean's interval)."""
    rng = np.random.default_rng(seed)
    n = correct.shape[0]
    boots = correct[rng.integers(0, n, size=(n_boot, n))].mean(axis=1)
    return np.percentile(boots, 2.5, axis=0), np.percentile(boots, 97.5, axis=0)


def plot(curves: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]], k: int, path: Path) -> Path:
    """Accuracy over the fraction of the reach, with 95 % bootstrap bands."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    styles = {"all": "-", "unseen": "--"}
    colors = {"hint": "tab:blue", "pft": "tab:orange"}
    for label, (acc, lo, hi) in curves.items():
        name, subset = label.split("/")
        ax.plot(
            FRACTIONS * 100,
            acc * 100,
            styles[subset],
            color=colors.get(name, "k"),
            label=f"{name.upper()} ({'all test targets' if subset == 'all' else 'unseen targets'})",
        )
        ax.fill_between(
            FRACTIONS * 100, lo * 100, hi * 100, color=colors.get(name, "k"), alpha=0.12
        )
    ax.axhline(100.0 / k, color="grey", lw=0.8, ls=":", label=f"chance (1/{k})")
    ax.set_xlabel("fraction of the reach observed (%)")
    ax.set_ylabel("top-1 accuracy (%)")
    ax.set_ylim(0, 100)
    ax.set_title("hint_grid (176 targets, depthcam30, 0–4 training reaches per target)")
    ax.title.set_fontsize(9)
    ax.legend(fontsize=8, loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--epochs", type=int, default=None, help="HINT epochs (default: config's)")
    ap.add_argument("--gamma", type=float, default=None, help="HINT discount (default: config's)")
    ap.add_argument(
        "--no-hand-residual",
        action="store_true",
        help="HINT outputs the target itself (the paper's Fig. 2), not its offset from the hand",
    )
    ap.add_argument("--no-pft", action="store_true", help="skip PFT")
    ap.add_argument("--out", type=Path, default=Path("docs/figures/hint_vs_pft.png"))
    ap.add_argument("--population", default="hint", help="people (default: hint)")
    ap.add_argument("--subjects", type=int, default=PAPER_SUBJECTS["hint"], help="default: 1")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)

    people = parse_population(args.population)
    print(f"people: {args.subjects} subject(s) drawn from population {args.population!r}")
    proto = hint_protocol(args.seed, population=people, subjects=args.subjects)
    k = proto.dataset.layout.n_targets
    unseen_mask = np.isin(proto.test.targets, proto.unseen_targets)
    print(
        f"hint_grid: {len(proto.dataset)} reaches; train {len(proto.train)}, test {len(proto.test)}"
        f" ({int(unseen_mask.sum())} test reaches on {proto.unseen_targets.size} unseen targets)"
    )
    opts: dict[str, object] = {"seed": args.seed}
    if args.epochs is not None:
        opts["epochs"] = args.epochs
    if args.gamma is not None:
        opts["gamma"] = args.gamma
    if args.no_hand_residual:
        opts["hand_residual"] = False
    predictors: dict[str, Predictor] = {"hint": make("hint", **opts)}
    if not args.no_pft:
        # 0-4 reaches per class: PFT pools the covariance of 1-reach classes and leaves classes
        # with no reach out (probability 0) -- it cannot name a target it never saw.
        predictors["pft"] = make("pft", small_classes="pool")

    curves: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
    for name, pred in predictors.items():
        t0 = time.perf_counter()
        pred.fit(proto.train)
        fit_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = evaluate_offline(pred, proto.test, grid=FRACTIONS)
        eval_s = time.perf_counter() - t0
        correct = res.curve_time  # (N, F) tie-aware correctness by time fraction
        lat = res.m3["median"]
        print(
            f"{name}: fit {fit_s:.1f} s, eval {eval_s:.1f} s, median update {lat:.3f} ms "
            "(one thread)"
        )
        for subset, rows in (("all", slice(None)), ("unseen", unseen_mask)):
            c = correct[rows]
            if c.shape[0] == 0:
                continue
            lo, hi = accuracy_band(c, seed=args.seed)
            curves[f"{name}/{subset}"] = (c.mean(axis=0), lo, hi)

    header = "fraction  " + "  ".join(f"{label:>12s}" for label in curves)
    print(header)
    for j, f in enumerate(FRACTIONS):
        row = "  ".join(f"{100 * acc[j]:11.1f}%" for acc, _, _ in curves.values())
        print(f"{f:8.2f}  {row}")
    for label, (acc, lo, hi) in curves.items():
        plateau = slice(math.floor(0.8 * FRACTIONS.size), None)  # last 20 % of the reach
        print(
            f"{label}: mean accuracy over the last 20 % of the reach "
            f"{100 * acc[plateau].mean():.1f}%"
            f"; at 100 %: {100 * acc[-1]:.1f}% [95 % CI {100 * lo[-1]:.1f}, {100 * hi[-1]:.1f}]"
        )
    path = plot(curves, k, args.out)
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
