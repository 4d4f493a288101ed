"""FST-Trans on the `assembly` scene: MPJPE and FDE against zero-velocity and an LTD-style
DCT + GCN model, plus the ablations without the velocity–acceleration loss (α = 0) and without
the DCT (FST-Trans paper, Tables 1, 7, 8).

Protocol: synthesized assembly task sequences (continuous motion of the 13-joint upper body,
30 Hz); train on the sequences of some subjects, test on the sequences of held-out subjects.
Test windows: H = 25 observed frames, F future frames, every `--test-stride` frames of each test
sequence. Writes the table to stdout and docs/figures/fst_trans.png (error over the horizon).

People: the paper's nine (Sec. 4.1: "performed by nine different people"), population
``fst_trans`` of `human_models.population` (the default spreads) with 9 subjects and two task
sequences each, two of them held out; ``--population NAME`` (a name of ``POPULATIONS`` or a
spread), ``--subjects N`` and ``--sequences N`` override (``--population published --subjects 6
--sequences 12``: the people and sequences of the runs before the paper presets).

    python scripts/experiments_fst.py              # CPU defaults (24 epochs)
    python scripts/experiments_fst.py --jobs 2     # train the models in two processes

(what it gave is in docs/results_fst.md)
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

from human_models.population import PAPER_SUBJECTS

ROOT = Path(__file__).resolve().parents[1]


def _models(args: argparse.Namespace) -> dict[str, tuple[str, dict[str, Any]]]:
    common = {
        "history": args.history,
        "horizon": args.horizon,
        "epochs": args.epochs,
        "seed": args.seed,
        "progress": False,
    }
    return {
        "zero-velocity": ("zero_velocity", {"history": args.history, "horizon": args.horizon}),
        "LTD-GCN": ("ltd_gcn", dict(common)),
        "FST-Trans": ("fst_trans", dict(common)),
        "FST-Trans α=0 (no vel–acc loss)": ("fst_trans", {**common, "vel_acc_alpha": 0.0}),
        "FST-Trans w/o DCT": ("fst_trans", {**common, "use_dct": False}),
    }


def _data(args: argparse.Namespace):
    from human_models.population import parse_population
    from human_models.synthesis import synthesize

    ds = synthesize(
        "assembly",
        n_per_class=2,
        subjects=args.subjects,
        sensor=None if args.sensor == "none" else args.sensor,
        seed=args.seed,
        n_sequences=args.sequences or 2 * args.subjects,
        population=parse_population(args.population),
    )
    subjects = ds.subjects
    test_subjects = list(subjects[-args.test_subjects :])
    train, test = ds.split("subject", test_subjects=test_subjects)
    return train, test, test_subjects


def _run(job: tuple[str, str, dict[str, Any], argparse.Namespace]) -> dict[str, Any]:
    """Fit one model and forecast every test window (runs in a worker process)."""
    import torch

    torch.set_num_threads(1)
    from baselines.forecast_baselines import motion_windows, sequence_motions
    from baselines.registry import make

    label, name, cfg, args = job
    train, test, _ = _data(args)
    t0, c0 = time.perf_counter(), time.process_time()
    pred = make(name, **cfg).fit(train)
    fit_s, fit_cpu = time.perf_counter() - t0, time.process_time() - c0
    windows = motion_windows(sequence_motions(test), args.history, args.horizon, args.test_stride)
    H = args.history
    out = np.empty_like(windows[:, H:])
    lat = []
    for i, w in enumerate(windows):
        t = time.perf_counter()
        out[i] = pred.forecast(w[:H])
        lat.append(time.perf_counter() - t)
    return {
        "label": label,
        "pred": out,
        "truth": windows[:, H:],
        "fit_s": fit_s,
        "fit_cpu_s": fit_cpu,
        "forecast_ms": 1e3 * float(np.median(lat)),
        "train_loss": list(getattr(pred, "train_loss", [])),
    }


def _parse_args(argv: list[str] | None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--epochs", type=int, default=24)
    ap.add_argument("--history", type=int, default=25, help="H frames (paper: 25)")
    ap.add_argument("--horizon", type=int, default=30, help="F frames (paper: 100)")
    ap.add_argument("--population", default="fst_trans", help="people (default: fst_trans)")
    ap.add_argument("--subjects", type=int, default=PAPER_SUBJECTS["fst_trans"], help="default: 9")
    ap.add_argument(
        "--sequences", type=int, default=0, help="task sequences of 12 reaches (0: two per subject)"
    )
    ap.add_argument("--test-subjects", type=int, default=2)
    ap.add_argument("--test-stride", type=int, default=5)
    ap.add_argument("--sensor", default="none", help="sensor preset for the joints, or none")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (1 thread each)")
    ap.add_argument(
        "--only", default="", help="comma-separated model labels to run, exactly (default: all)"
    )
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "fst_trans.png")
    return ap.parse_args(argv)


def run_jobs(args: argparse.Namespace) -> list[dict[str, Any]]:
    """Fit and score the models (``--only``: those labels), in ``--jobs`` processes; results in
    the order of `_models`."""
    jobs = [(label, name, cfg, args) for label, (name, cfg) in _models(args).items()]
    if args.only:
        keys = [k.strip() for k in args.only.split(",") if k.strip()]
        jobs = [j for j in jobs if j[0] in keys]
        if not jobs:
            raise SystemExit(f"--only {args.only!r} matches none of {list(_models(args))}")
    # the most expensive job (w/o DCT: L = H + F temporal tokens) first, for load balance
    order = sorted(range(len(jobs)), key=lambda i: not jobs[i][0].endswith("w/o DCT"))
    done: dict[int, dict[str, Any]] = {}
    with ProcessPoolExecutor(max(1, args.jobs)) as ex:
        futures = {ex.submit(_run, jobs[i]): i for i in order}
        for fut in as_completed(futures):
            r = done[futures[fut]] = fut.result()
            print(
                f"  {r['label']}: trained in {r['fit_s']:.0f} s wall, {r['fit_cpu_s']:.0f} s CPU",
                flush=True,
            )
    return [done[i] for i in range(len(jobs))]


def print_table(results: list[dict[str, Any]]) -> None:
    """MPJPE and FDE (all joints and the right hand), fit time and forecast latency."""
    from baselines.forecast_baselines import HAND_JOINT, fde, mpjpe

    hand = HAND_JOINT["right"]
    n_win = len(results[0]["truth"])
    print(f"\n{n_win} test windows; errors in metres (mean over windows)\n")
    head = f"{'model':34s} {'MPJPE':>7s} {'FDE':>7s} {'hand MPJPE':>10s} {'hand FDE':>9s}"
    print(head + f" {'fit s':>6s} {'ms/forecast':>11s}")
    print("-" * (len(head) + 19))
    for r in results:
        p, t = r["pred"], r["truth"]
        ph, th = p[:, :, hand : hand + 1], t[:, :, hand : hand + 1]
        print(
            f"{r['label']:34s} {mpjpe(p, t):7.4f} {fde(p, t):7.4f} {mpjpe(ph, th):10.4f} "
            f"{fde(ph, th):9.4f} {r['fit_s']:6.0f} {r['forecast_ms']:11.2f}"
        )


def plot(results: list[dict[str, Any]], args: argparse.Namespace) -> None:
    """MPJPE over the forecast horizon, one line per model, to ``args.out``."""
    import matplotlib

    from baselines.forecast_baselines import mpjpe_per_frame

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    t_s = np.arange(1, args.horizon + 1) / 30.0
    for r in results:
        ax.plot(t_s, mpjpe_per_frame(r["pred"], r["truth"]), label=r["label"])
    ax.set_xlabel("forecast horizon (s)")
    ax.set_ylabel("MPJPE (m), 13 joints")
    n_win = len(results[0]["truth"])
    ax.set_title(f"assembly, held-out subjects ({n_win} windows, H={args.history})")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"\nwrote {args.out}")


def main(argv: list[str] | None = None) -> int:
    args = _parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    t_start = time.perf_counter()
    train, test, test_subjects = _data(args)
    print(
        f"people: population {args.population!r}; "
        f"assembly: {len(train)} training reaches ({len(train.subjects)} subjects), "
        f"{len(test)} test reaches (held-out subjects {test_subjects}); H={args.history}, "
        f"F={args.horizon} at 30 Hz, {args.epochs} epochs, seed {args.seed}",
        flush=True,
    )
    results = run_jobs(args)
    print_table(results)
    plot(results, args)
    cpu = sum(r["fit_cpu_s"] for r in results)
    print(
        f"total runtime {time.perf_counter() - t_start:.0f} s wall (--jobs {args.jobs}); "
        f"training CPU time {cpu:.0f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
