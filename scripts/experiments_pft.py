"""Reproduce the PFT paper's offline figures on synthesized reaches (Pérez-D'Arpino & Shah 2015).

    python scripts/experiments_pft.py [--libraries 25] [--quick] [--out docs/figures]
        [--population pft] [--subjects 1]

People: the paper's one person (Sec. VI: "recording the demonstrations from the same person that
executes the task"), population ``pft`` of `human_models.population` (spread 0) with 1 subject;
``--population NAME`` (any name of ``POPULATIONS``, or a spread) and ``--subjects N`` override.
What it gave: docs/results_pft.md.

1. Realism check (Table I): PFT on ``sort_bins``, ``vicon120`` sensor, 10 training reaches per
   class, random libraries with 5 test reaches per class; M1, M2, M3, M4 side by side with the
   paper's row "PFT 1-axis ML"; accuracy curve -> ``pft_sort_bins_curve.png``.
2. PFT against GMM at comparable runtime (Fig. 8) -> ``pft_vs_gmm.png``, ``pft_minus_gmm.png``
   (paper's hand features) and ``pft_vs_gmm_hand_start.png``, ``pft_minus_gmm_hand_start.png``.
3. Task-prior hit-rate sweep 10–90 % on ``grid_3x3`` (Fig. 7b) -> ``prior_sweep_grid_3x3.png``.
4. Performance surface over 4–14 training reaches (Fig. 5a) -> ``pft_surface.png`` (skipped
   with --quick).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from baselines.gmm import GMM
from baselines.pft import PFT
from human_models.data import ReachDataset
from human_models.population import PAPER_SUBJECTS, parse_population
from human_models.prior import synthetic_prior
from human_models.synthesis import synthesize
from leaderboard.protocol.offline import OfflineResult, evaluate_offline
from leaderboard.protocol.surface import performance_surface
from leaderboard.publish.plots import plot_curves, plot_difference, plot_surface

#: Pérez-D'Arpino & Shah 2015, Table I, row "PFT 1-axis ML" (12 classes): M1 and M2 in %, M3 in
#: ms, and M4 as % correct (value) at % of the trajectory observed (key)
PAPER_PFT_1AXIS = {
    "M1": 97.16,
    "M2": 92.03,
    "M3_ms": 4.96,
    20: 73.26,
    43: 89.55,
    60: 95.76,
    80: 98.06,
}
#: the same table, row "GMM 1-axis ML"
PAPER_GMM_1AXIS = {
    "M1": 99.44,
    "M2": 84.58,
    "M3_ms": 6.10,
    20: 57.08,
    43: 85.83,
    60: 96.94,
    80: 99.24,
}
TABLE_FRACTIONS = (0.2, 0.43, 0.6, 0.8)


def rrsv(
    factory, data, n_train: int, n_libraries: int, n_test: int = 5, priors=None, seed: int = 0
) -> OfflineResult:
    """Random libraries (PFT Sec. V-A) with `n_test` test reaches per class each."""
    out = []
    for lib in range(n_libraries):
        s = seed + 1000 * n_train + lib
        train, test = data.split("random", n_train_per_class=n_train, seed=s)
        rng = np.random.default_rng(s)
        classes = test.motion_classes()
        pick = sorted(
            i
            for c in np.unique(classes)
            for i in rng.permutation(np.flatnonzero(classes == c))[:n_test]
        )
        test = test.subset(pick)
        pred = factory().fit(train)
        pr = None if priors is None else priors(test, rng)
        out.append(evaluate_offline(pred, test, priors=pr))
    return OfflineResult.concatenate(out)


def table_row(name: str, r: OfflineResult) -> str:
    acc = r.accuracy_at(TABLE_FRACTIONS)
    return (
        f"| {name} | {r.m1:.1f} | {r.m2:.1f} | {r.m3['mean']:.3f} | "
        + " | ".join(f"{a:.1f}" for a in acc)
        + " |"
    )


def paper_row(name: str, p: dict) -> str:
    return (
        f"| {name} | {p['M1']:.1f} | {p['M2']:.1f} | {p['M3_ms']:.2f} | "
        + " | ".join(f"{p[round(100 * f)]:.1f}" for f in TABLE_FRACTIONS)
        + " |"
    )


HEADER = (
    "| method | M1 % | M2 % | M3 ms | M4@20 % | M4@43 % | M4@60 % | M4@80 % |\n"
    "|---|---|---|---|---|---|---|---|"
)


def realism_check(sort, args: argparse.Namespace) -> None:
    """1. PFT against Table I's row "PFT 1-axis ML"; accuracy curve."""
    pft = rrsv(PFT, sort, 10, args.libraries)
    pft_s = rrsv(lambda: PFT(features="hand_start"), sort, 10, args.libraries)
    print(
        f"\n## 1. Realism check: sort_bins, vicon120, 10 train/class, {args.libraries} libraries "
        f"x 5 test/class ({pft.n_reaches} tests)\n"
    )
    print(HEADER)
    print(paper_row("paper: PFT 1-axis ML (Table I)", PAPER_PFT_1AXIS))
    print(table_row("ours: PFT, hand in targets' frame (paper's features)", pft))
    print(table_row("ours: PFT, hand relative to reach start", pft_s))
    print(
        f"\nPFT accuracy at one third of the reach: {pft.accuracy_at([1 / 3])[0]:.1f} % "
        f"(hand), {pft_s.accuracy_at([1 / 3])[0]:.1f} % (hand_start); paper: >= 70 %"
    )
    plot_curves(
        {"PFT (hand)": pft, "PFT (hand_start)": pft_s},
        args.out / "pft_sort_bins_curve.png",
        title="PFT, sort_bins, vicon120, 10 train/class",
    )


def pft_vs_gmm(sort, args: argparse.Namespace) -> None:
    """2. PFT against GMM with 1, 2, 5 components and the runtime-matched difference (Fig. 8)."""
    gmm_rows = {}
    for m in (1, 2, 5):
        gmm_rows[m] = rrsv(lambda m=m: GMM(max_components=m), sort, 10, args.gmm_libraries)
    pft_g = rrsv(PFT, sort, 10, args.gmm_libraries)
    print(
        f"\n## 2. PFT vs GMM, sort_bins, vicon120, 10 train/class, {args.gmm_libraries} libraries\n"
    )
    print(HEADER)
    print(paper_row("paper: GMM 1-axis ML (Table I)", PAPER_GMM_1AXIS))
    print(table_row("ours: PFT", pft_g))
    for m, r in gmm_rows.items():
        print(table_row(f"ours: GMM, BIC over 1..{m} components", r))
    comparable = min(gmm_rows, key=lambda m: abs(gmm_rows[m].m3["median"] - pft_g.m3["median"]))
    g = gmm_rows[comparable]
    print(
        f"\nruntime-matched GMM: max_components={comparable} (median {g.m3['median']:.3f} ms vs "
        f"PFT {pft_g.m3['median']:.3f} ms); PFT − GMM at 20/43/60/80 %: "
        + ", ".join(
            f"{d:+.1f}" for d in pft_g.accuracy_at(TABLE_FRACTIONS) - g.accuracy_at(TABLE_FRACTIONS)
        )
    )
    plot_curves(
        {"PFT": pft_g, **{f"GMM ≤{m} comp.": r for m, r in gmm_rows.items()}},
        args.out / "pft_vs_gmm.png",
        title="PFT vs GMM, sort_bins",
    )
    plot_difference(
        pft_g,
        g,
        args.out / "pft_minus_gmm.png",
        title=f"PFT − GMM (≤{comparable} components, similar runtime)",
    )


def pft_vs_gmm_hand_start(sort, args: argparse.Namespace) -> None:
    """2b. The same comparison with start-relative hand features (cancels the start jitter)."""
    hs = {"PFT": rrsv(lambda: PFT(features="hand_start"), sort, 10, args.gmm_libraries)}
    for m in (1, 2):
        hs[f"GMM ≤{m} comp."] = rrsv(
            lambda m=m: GMM(features="hand_start", max_components=m), sort, 10, args.gmm_libraries
        )
    print("\nwith features='hand_start' (hand relative to the reach start):\n")
    print(HEADER)
    for name, r in hs.items():
        print(table_row(f"ours: {name}, hand_start", r) + f" median {r.m3['median']:.3f} ms")
    plot_curves(hs, args.out / "pft_vs_gmm_hand_start.png", title="PFT vs GMM, hand_start")
    plot_difference(
        hs["PFT"],
        hs["GMM ≤1 comp."],
        args.out / "pft_minus_gmm_hand_start.png",
        title="PFT − GMM (≤1 component), hand_start features",
    )


def _people_data(layout: str, n_per_class: int, args: argparse.Namespace) -> ReachDataset:
    """`n_per_class` reaches per motion class in `layout` by the script's people (Vicon)."""
    return synthesize(
        layout,
        n_per_class=n_per_class,
        subjects=args.subjects,
        sensor="vicon120",
        seed=args.seed,
        population=args.people,
    )


def prior_sweep(args: argparse.Namespace) -> None:
    """3. Task-prior hit rate 10–90 % on grid_3x3 (Fig. 7b)."""
    grid = _people_data("grid_3x3", 20, args)
    k = grid.layout.n_targets
    sweep = {"motion only": rrsv(PFT, grid, 10, args.libraries)}
    for hr in (0.1, 0.2, 0.3, 0.5, 0.7, 0.9):

        def priors(test, rng, hr=hr):
            return [synthetic_prior(t.target, k, hr, rng) for t in test]

        sweep[f"hit rate {int(100 * hr)} %"] = rrsv(PFT, grid, 10, args.libraries, priors=priors)
    base = sweep["motion only"]
    print(
        "\n## 3. Task-prior sweep, grid_3x3, vicon120, 10 train/class, "
        f"{args.libraries} libraries\n"
    )
    print(
        "| prior | acc@0 % | acc@20 % | acc@43 % | acc@60 % | acc@80 % | M2 % "
        "| Δ M2 vs motion only |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, r in sweep.items():
        a = r.accuracy_at((0.0, 0.2, 0.43, 0.6, 0.8))
        print(
            f"| {name} | "
            + " | ".join(f"{v:.1f}" for v in a)
            + f" | {r.m2:.1f} | {r.m2 - base.m2:+.1f} |"
        )
    plot_curves(
        sweep, args.out / "prior_sweep_grid_3x3.png", title="PFT + task prior (hit rate), grid_3x3"
    )


def surface(sort, args: argparse.Namespace) -> None:
    """4. Accuracy at one third of the reach over 4–14 training reaches (Fig. 5a)."""
    surf = performance_surface(
        PFT,
        sort,
        train_sizes=range(4, 15),
        n_libraries=min(args.libraries, 10),
        n_test_per_class=5,
        seed=args.seed,
    )
    plot_surface(surf, args.out / "pft_surface.png", title="PFT performance surface, sort_bins")
    print("\n## 4. Performance surface: accuracy at one third of the reach by training size\n")
    print("| train/class | " + " | ".join(str(n) for n in surf.train_sizes) + " |")
    print("|---|" + "---|" * len(surf.train_sizes))
    print("| acc@33 % | " + " | ".join(f"{v:.1f}" for v in surf.at(1 / 3)) + " |")


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--libraries", type=int, default=25)
    ap.add_argument("--gmm-libraries", type=int, default=10)
    ap.add_argument("--quick", action="store_true", help="skip the performance surface")
    ap.add_argument("--out", type=Path, default=Path("docs/figures"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--population",
        default="pft",
        help="people: a name of human_models.population.POPULATIONS or a spread (default: pft)",
    )
    ap.add_argument(
        "--subjects", type=int, default=PAPER_SUBJECTS["pft"], help="people (default: 1)"
    )
    args = ap.parse_args()
    t0 = time.time()
    args.people = parse_population(args.population)
    print(f"people: {args.subjects} subject(s) drawn from population {args.population!r}")
    sort = _people_data("sort_bins", 15, args)
    realism_check(sort, args)
    pft_vs_gmm(sort, args)
    pft_vs_gmm_hand_start(sort, args)
    prior_sweep(args)
    if not args.quick:
        surface(sort, args)
    print(f"\nfigures in {args.out}/; total {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
