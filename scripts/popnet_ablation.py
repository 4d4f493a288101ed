"""What each ingredient of PopNet buys, on new people of the standard suite's tasks.

    python scripts/popnet_ablation.py [--out out/popnet_ablation] [--max-reaches 60]

Every variant is pretrained with the same small budget (`BUDGET`: fewer sets and steps than the
shipped network) and calibrated on each task's fitted part, weights frozen:

- domain randomized: every layout, drawn copies, people around the ``recorded`` population,
  random trackers (the shipped recipe);
- one layout: ``sort_bins`` as built only (random trackers and spreads still);
- unseen layouts: every layout but ``hint_grid`` and ``assembly`` (their tasks are then scenes
  the network never saw);
- raw differences: frame differences instead of the Kalman filter;
- T = 1: the domain-randomized network without calibration;
- tokens vs a fixed-K head, both trained on the task's own fitted reaches (`ON_TASK_STEPS`);
- the shipped network (when built) and ``constant_velocity``.

Then the shipped network on recorded-format files (`experiments_recorded.recorded_dataset`: a
CSV loaded with a fitted layout, in the scene's frame and moved and in cm), split by subject.
Prints Markdown tables and writes ``results.json`` under `--out`.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from experiments_recorded import recorded_dataset
from popnet_eval import builtin, evaluate, on_task, pretrained

from baselines.base import Predictor
from baselines.popnet import PopNet, shipped_path
from baselines.registry import make
from human_models.fileio import atomic_write
from leaderboard.protocol.data import TaskData
from leaderboard.protocol.offline import evaluate_offline
from leaderboard.protocol.realism import early_accuracy
from leaderboard.protocol.suites import STANDARD

#: the pretraining budget of every variant (the shipped network: 160 sets, 150 reaches, 4000)
BUDGET = {"pretrain_sets": 36, "pretrain_reaches": 120, "steps": 600}
ON_TASK_STEPS = 300
VARIANTS: dict[str, dict[str, object]] = {
    "domain randomized": {},
    "one layout (sort_bins)": {"layouts": ["sort_bins"], "perturb": False},
    "without hint_grid, assembly": {"layouts": ["sort_bins", "grid_2x2", "grid_3x3", "handover"]},
    "raw differences": {"filter": "raw"},
}


def _factories(folder: Path) -> dict[str, Callable[[TaskData], Predictor]]:
    out: dict[str, Callable[[TaskData], Predictor]] = {}
    for name, kw in VARIANTS.items():
        path = folder / f"{name.split()[0]}_{len(out)}.npz"
        PopNet.pretrain(**{**BUDGET, **kw}).save(path)  # type: ignore[arg-type]
        out[name] = pretrained(path, calibrate=True)
        if not kw:
            out["domain randomized, T = 1"] = pretrained(path, calibrate=False)
    out["tokens, trained on the task"] = on_task(steps=ON_TASK_STEPS)
    out["fixed-K head, trained on the task"] = on_task(steps=ON_TASK_STEPS, head="fixed")
    if shipped_path().is_file():
        out["shipped network"] = pretrained(shipped_path(), calibrate=True)
    out["constant_velocity"] = builtin("constant_velocity")
    return out


def _print(results: dict[str, dict[str, dict[str, float]]]) -> None:
    tasks = [t.name for t in STANDARD.tasks]
    print("| variant | " + " | ".join(tasks) + " | mean early % | NLL | Brier | ECE % |")
    print("|---|" + "---|" * (len(tasks) + 4))
    for name, rows in results.items():
        cells = [f"{rows[t]['early']:.1f}" for t in tasks]
        m = rows["mean"]
        cells += [f"{m['early']:.1f}", f"{m['nll']:.3f}", f"{m['brier']:.3f}", f"{m['ece']:.1f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")


def recorded(folder: Path) -> dict[str, dict[str, float]]:
    """Early accuracy % of the shipped network and constant velocity on recorded-format
    files, 2 of 6 subjects held out."""
    out: dict[str, dict[str, float]] = {}
    for scene in ("table6", "assembly"):
        for frame in ("robot", "moved"):
            ds = recorded_dataset(scene, frame, 0, folder)
            train, test = ds.split("subject", test_fraction=1 / 3, seed=0)
            row = {}
            shipped = PopNet.load(shipped_path())
            shipped.calibrate(train)
            preds: dict[str, Predictor] = {
                "shipped network": shipped,
                "constant_velocity": make("constant_velocity").fit(train),
            }
            for name, pred in preds.items():
                res = evaluate_offline(pred, test, pass_start=False)
                row[name] = float(early_accuracy(res).mean())
                row[f"{name} NLL"] = float(res.nll.mean())
            out[f"{scene} ({frame})"] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("out/popnet_ablation"))
    ap.add_argument("--max-reaches", type=int, default=60, help="test reaches per task")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    args.out.mkdir(parents=True, exist_ok=True)
    results = evaluate(_factories(args.out), STANDARD.tasks, args.seeds, args.max_reaches)
    _print(results)
    rec = {}
    if shipped_path().is_file():
        with tempfile.TemporaryDirectory() as tmp:
            rec = recorded(Path(tmp))
        print("\n| file | shipped network early % | constant_velocity early % |")
        print("|---|---|---|")
        for k, r in rec.items():
            print(f"| {k} | {r['shipped network']:.1f} | {r['constant_velocity']:.1f} |")
    blob = {"budget": BUDGET, "results": results, "recorded": rec}
    atomic_write(args.out / "results.json", json.dumps(blob, indent=1, default=float))
    print(f"\nwrote {args.out / 'results.json'}")


if __name__ == "__main__":
    main()
