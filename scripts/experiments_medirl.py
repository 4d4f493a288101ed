"""MEDIRL on the handover scene, the paper's protocol (Mitra et al., Sec. V).

200 synthesized reaches (50 per bowl, 10 subjects), 10-fold cross-validation (180 train / 20
test per fold; ``--folds 1`` = one 180/20 split, ``--max-folds`` runs only the first folds).
For each sensor (``kinect30``, ``mediapipe30``) one model is trained per fold (the reward is
learned from re-tracked motion in all cases, paper Sec. V) and evaluated with re-tracking on and
off. Reported: accuracy by the fraction of the straight start→end distance covered (on the
clean truth), the DTW forecast cost by the same fraction, and the paper's headline targets;
first, the scene's geometry at 50 % (`print_halfway_detours`).

People: the paper's 10 participants (Sec. IV-A: "8 males and 2 females", arm length 57.83 cm,
SD 2.5), population ``medirl`` of `human_models.population` with 10 subjects (handedness not
modelled); ``--population NAME`` (a name of ``POPULATIONS`` or a spread) and ``--subjects N``
override (``--population published`` is the people of the runs before the paper presets).

    python scripts/experiments_medirl.py --max-folds 2
    python scripts/experiments_medirl.py --sensors none kinect30 mediapipe30 --ceiling
    python scripts/experiments_medirl.py --sensors none kinect30 mediapipe30 \
        --config '{"grid_size": 39}'

(the third: 2 cm cells as in the paper over our larger grid region). What these gave is in
docs/results_medirl.md. Writes docs/figures/medirl_accuracy.png (the committed one is the second
command's; ``--out`` puts another run's elsewhere).

``--ceiling`` adds, per sensor, what the partial path tells at all: a gradient-boosting classifier
(scikit-learn) trained on causal features of every prefix of the training reaches (8 resampled
positions relative to the first frame, the current position and velocity, the frame count; a
lost frame holds the last valid one), scored at the same fractions on the same folds, once on
the tracked path and once on the path the fold's re-tracking module makes of it. It is not a
predictor of the benchmark: it measures how much the path tells a model trained for this one
task (what one such model reaches, not a proof that none can do better).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import torch

from baselines.base import frames_of
from baselines.forecast_baselines import fill_missing
from baselines.medirl import (
    MedirlPredictor,
    detour_feature,
    distance_fraction,
    forecast_dtw_cost,
)
from human_models import Layout
from human_models.data import ReachDataset
from human_models.population import PAPER_SUBJECTS, parse_population
from human_models.sensors import apply_sensor
from human_models.synthesis import synthesize

FRACTIONS = np.round(np.arange(0.1, 1.01, 0.1), 2)
HALF = int(np.flatnonzero(FRACTIONS == 0.5)[0])  # index of 50 % of the distance


def evaluate(
    pred: MedirlPredictor, clean: ReachDataset, noisy: ReachDataset, idx: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(N, F) correct top prediction and (N, F) forecast DTW cost (m) at each distance fraction."""
    hits = np.zeros((len(idx), len(FRACTIONS)))
    dtw = np.full((len(idx), len(FRACTIONS)), np.nan)
    for n, i in enumerate(idx):
        truth = clean[int(i)].hand
        frac = distance_fraction(truth)
        at = [int(np.argmax(frac >= f - 1e-9)) for f in FRACTIONS]
        pred.reset(clean.layout)
        beliefs = [pred.update(f) for f in frames_of(noisy[int(i)])]
        for q, k in enumerate(at):
            b = beliefs[k]
            hits[n, q] = b.top == clean[int(i)].target
            if b.forecast is not None and k + 1 < len(truth):
                dtw[n, q] = forecast_dtw_cost(b.forecast, truth[k + 1 :])
    return hits, dtw


def prefix_features(xy: np.ndarray, k: int) -> np.ndarray:
    """Causal features of the prefix ``xy[: k + 1]`` (metres, frames): 8 positions resampled in
    time relative to the first, the current position, the velocity over the last 3 frames and
    k."""
    h = xy[: k + 1]
    s = np.linspace(0, k, 8)
    pts = np.column_stack([np.interp(s, np.arange(k + 1), h[:, d]) for d in range(2)])
    back = min(3, k)
    vel = (h[-1] - h[k - back]) / max(back, 1)
    return np.concatenate([(pts - h[0]).ravel(), h[-1], vel, [k]])


def ceiling_hits(
    clean: ReachDataset, paths: list[np.ndarray], train_idx: np.ndarray, test_idx: np.ndarray
) -> np.ndarray:
    """(N, F) correct top class of the prefix classifier (see ``--ceiling``) at each fraction,
    trained and scored on `paths` (one (T, 2) tracked path per reach of `clean`, no NaN)."""
    from sklearn.ensemble import HistGradientBoostingClassifier

    x, y = [], []
    for i in train_idx:
        for k in range(3, len(paths[int(i)])):
            x.append(prefix_features(paths[int(i)], k))
            y.append(clean[int(i)].target)
    model = HistGradientBoostingClassifier(max_iter=200, random_state=0).fit(x, y)
    hits = np.zeros((len(test_idx), len(FRACTIONS)))
    for n, i in enumerate(test_idx):
        frac = distance_fraction(clean[int(i)].hand)
        xy = paths[int(i)]
        feats = [prefix_features(xy, max(int(np.argmax(frac >= f - 1e-9)), 3)) for f in FRACTIONS]
        hits[n] = model.predict(np.array(feats)) == clean[int(i)].target
    return hits


def _xy_filled(hand: np.ndarray) -> np.ndarray:
    """(T, 2) x, y of a tracked hand path (T, 3), a lost frame holding the last valid one."""
    return fill_missing(np.asarray(hand)[:, None, :2])[:, 0]


def print_halfway_detours(layout: Layout) -> None:
    """For each target, the bowl whose Eq. 3 detour is smallest at the point halfway along the
    straight line from the nominal start to the target: how little the path's cells tell the two
    apart at 50 % (the detour is ``-log f_d`` with a scale of 1 m)."""
    start, goals = layout.starts[0, :2], layout.targets[:, :2]
    half = start + 0.5 * (goals - start)  # (K, 2)
    detour = -np.log(detour_feature(half, start, goals, 1.0))  # (K goals, K points)
    heading = np.degrees(np.arctan2(*(goals - start).T[::-1]))
    print("halfway along the straight line to each bowl, the smallest detour (Eq. 3) of a path")
    print("through that point with respect to another bowl:")
    for k, name in enumerate(layout.target_names):
        others = [j for j in range(len(goals)) if j != k]
        j = min(others, key=lambda j: detour[j, k])
        print(
            f"  {name:>8s}: {detour[j, k] * 100:4.1f} cm with respect to "
            f"{layout.target_names[j]} ({abs(heading[j] - heading[k]):.1f} degrees apart)"
        )


def _mean_dtw_mm(dtw: list[np.ndarray]) -> np.ndarray:
    """(F,) mean DTW cost (mm) per fraction over the reaches that have a forecast and a
    remainder (NaN where none has, e.g. at 100 %: nothing is left to forecast)."""
    d = np.vstack(dtw)
    n = np.isfinite(d).sum(axis=0)
    return np.where(n > 0, np.nansum(d, axis=0) / np.maximum(n, 1), np.nan) * 1000


def _json_object(text: str) -> dict:
    """The ``--config`` value: a JSON object of MedirlPredictor options."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as err:
        raise argparse.ArgumentTypeError(
            f"not JSON ({err}); e.g. '{{\"grid_size\": 39}}'"
        ) from None
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"needs a JSON object of options, got {text!r}")
    return value


def _parse_args() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--folds", type=int, default=10, help="k of k-fold CV (1: one 180/20 split)")
    ap.add_argument("--max-folds", type=int, default=None, help="run only the first folds")
    ap.add_argument("--sensors", nargs="+", default=["kinect30", "mediapipe30"])
    ap.add_argument("--irl-iterations", type=int, default=None)
    ap.add_argument("--lstm-epochs", type=int, default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--config", type=_json_object, default={}, help="MEDIRL options as a JSON object"
    )
    ap.add_argument("--ceiling", action="store_true", help="also score the prefix classifier")
    ap.add_argument("--out", default="docs/figures/medirl_accuracy.png")
    ap.add_argument("--population", default="medirl", help="people (default: medirl)")
    ap.add_argument("--subjects", type=int, default=PAPER_SUBJECTS["medirl"], help="default: 10")
    return ap.parse_args()


def _model_config(args: argparse.Namespace) -> dict:
    """The MEDIRL options of the run (checked here, before any training)."""
    cfg: dict = {"progress": False, "seed": args.seed}
    if args.irl_iterations is not None:
        cfg["irl_iterations"] = args.irl_iterations
    if args.lstm_epochs is not None:
        cfg["lstm_epochs"] = args.lstm_epochs
    cfg.update(args.config)
    MedirlPredictor(**cfg)  # an unknown or invalid option fails here
    return cfg


Results = dict[tuple[str, bool], dict[str, list[np.ndarray]]]
Ceiling = dict[tuple[str, str], list[np.ndarray]]


def run_folds(
    args: argparse.Namespace, cfg: dict, clean: ReachDataset, folds: list[np.ndarray]
) -> tuple[Results, Ceiling]:
    """Per sensor and fold: fit, evaluate with re-tracking on and off, and (``--ceiling``) score
    the prefix classifier on the tracked and the re-tracked paths."""
    n = len(clean)
    results: Results = {}
    ceiling: Ceiling = {}
    for sensor in args.sensors:
        rng = np.random.default_rng(args.seed + 1)
        noisy = ReachDataset([apply_sensor(t, sensor, rng) for t in clean], clean.layout)
        raw = [_xy_filled(t.hand) for t in noisy] if args.ceiling else []
        for fi, test_idx in enumerate(folds):
            train_idx = np.setdiff1d(np.arange(n), test_idx)
            t0 = time.perf_counter()
            model = MedirlPredictor(**cfg).fit(noisy.subset(train_idx))
            fit_s = time.perf_counter() - t0
            state = model.get_state()
            for rt in (True, False):
                pred = MedirlPredictor(**{**cfg, "retracking": rt})
                pred.restore(state, model.fitted_layout)
                hits, dtw = evaluate(pred, clean, noisy, test_idx)
                r = results.setdefault((sensor, rt), {"hits": [], "dtw": []})
                r["hits"].append(hits)
                r["dtw"].append(dtw)
            if args.ceiling:
                ceiling.setdefault((sensor, "tracked"), []).append(
                    ceiling_hits(clean, raw, train_idx, test_idx)
                )
                # the same classifier on the path this fold's re-tracking module makes of it
                rt = model.retracker()
                fused = [_xy_filled(rt.run(t.hand)) for t in noisy]
                ceiling.setdefault((sensor, "re-tracked"), []).append(
                    ceiling_hits(clean, fused, train_idx, test_idx)
                )
            print(f"{sensor} fold {fi + 1}/{len(folds)}: fit {fit_s:.1f} s", flush=True)
    return results, ceiling


def print_tables(
    results: Results, ceiling: Ceiling, folds: list[np.ndarray]
) -> dict[tuple[str, bool], np.ndarray]:
    """Accuracy and forecast cost by fraction, the accuracy at 50 % per fold; returns the mean
    accuracy (F,) per (sensor, re-tracking)."""
    header = "sensor       retrack " + " ".join(f"{f:>5.0%}" for f in FRACTIONS)
    print("\naccuracy by fraction of the distance to the target")
    print(header)
    summary = {}
    for (sensor, rt), r in results.items():
        acc = np.vstack(r["hits"]).mean(axis=0)
        summary[(sensor, rt)] = acc
        print(f"{sensor:12s} {rt!s:7s} " + " ".join(f"{a:5.2f}" for a in acc))
    for (sensor, path), hits in ceiling.items():
        acc = np.vstack(hits).mean(axis=0)
        tag = "clf" if path == "tracked" else "clf/rt"
        print(f"{sensor:12s} {tag:7s} " + " ".join(f"{a:5.2f}" for a in acc))
    print("\nforecast DTW cost (mean Euclidean distance along the alignment, mm)")
    print(header)
    for (sensor, rt), r in results.items():
        d = _mean_dtw_mm(r["dtw"])
        print(f"{sensor:12s} {rt!s:7s} " + " ".join(f"{x:5.0f}" for x in d))
    n_test = sum(len(f) for f in folds)
    print(f"\n{len(folds)} fold(s), {n_test} test reaches per row")
    for (sensor, rt), r in results.items():
        per_fold = " ".join(f"{h[:, HALF].mean():.2f}" for h in r["hits"])
        print(f"accuracy at 50 % per fold, {sensor} re-track {rt}: {per_fold}")
    return summary


def print_targets(
    results: Results, summary: dict[tuple[str, bool], np.ndarray], sensors: list[str]
) -> None:
    """The targets at 50 % and the paired re-tracking gain with its bootstrap interval."""
    for sensor in sensors:
        on = summary[(sensor, True)][HALF]
        print(
            f"target: >= 85 % at 50 % with re-tracking ({sensor}): {on:.0%} "
            f"{'MET' if on >= 0.85 else f'MISSED by {0.85 - on:.0%}'}"
        )
    if "mediapipe30" in sensors:
        on, off = summary[("mediapipe30", True)][HALF], summary[("mediapipe30", False)][HALF]
        print(
            f"target: mediapipe30 re-tracking > none at 50 %: {on:.0%} vs {off:.0%} "
            f"{'MET' if on > off else 'MISSED'}"
        )
    for sensor in sensors:
        # paired over the same test reaches: re-tracking on minus off, at 50 % and averaged over
        # the fractions, with a 95 % bootstrap interval (2000 resamples of the reaches)
        diff = np.vstack(results[(sensor, True)]["hits"]) - np.vstack(
            results[(sensor, False)]["hits"]
        )
        rng = np.random.default_rng(0)
        boot = rng.integers(0, len(diff), (2000, len(diff)))
        for label, d in (("at 50 %", diff[:, HALF]), ("mean over 10-100 %", diff.mean(axis=1))):
            lo, hi = np.percentile(d[boot].mean(axis=1), [2.5, 97.5])
            print(
                f"re-tracking gain {label} ({sensor}): {d.mean():+.1%} "
                f"[95 % CI {lo:+.1%}, {hi:+.1%}]"
            )


def plot(
    results: Results,
    summary: dict[tuple[str, bool], np.ndarray],
    ceiling: Ceiling,
    args: argparse.Namespace,
    n_folds: int,
) -> None:
    """Accuracy and forecast cost by fraction, one colour per sensor, to ``args.out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    # one colour per sensor; MEDIRL solid (re-tracking on) / dashed (off), the prefix classifier
    # dotted (tracked path) / dash-dot (re-tracked path)
    colour = {s: f"C{i}" for i, s in enumerate(args.sensors)}
    for (sensor, rt), acc in summary.items():
        kw = {"color": colour[sensor], "ls": "-" if rt else "--", "marker": "o", "ms": 4}
        label = f"MEDIRL, {sensor}, re-tracking {'on' if rt else 'off'}"
        axes[0].plot(FRACTIONS * 100, acc * 100, label=label, **kw)
        axes[1].plot(FRACTIONS * 100, _mean_dtw_mm(results[(sensor, rt)]["dtw"]), **kw)
    for (sensor, path), hits in ceiling.items():
        acc = np.vstack(hits).mean(axis=0)
        ls = ":" if path == "tracked" else "-."
        label = f"prefix classifier, {sensor}, {path} path"
        axes[0].plot(FRACTIONS * 100, acc * 100, ls, color=colour[sensor], label=label)
    axes[0].axhline(85, color="grey", lw=0.8)
    axes[0].set(xlabel="distance to target covered (%)", ylabel="accuracy (%)", ylim=(0, 102))
    axes[1].set(xlabel="distance to target covered (%)", ylabel="forecast DTW cost (mm)")
    fig.legend(loc="lower center", ncol=3, fontsize=7, frameon=False)
    fig.suptitle(f"MEDIRL, handover, {n_folds} fold(s) × 20 test reaches")
    fig.tight_layout(rect=(0, 0.17 if ceiling else 0.1, 1, 1))
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"wrote {out}")


def main() -> None:
    args = _parse_args()
    torch.set_num_threads(1)
    cfg = _model_config(args)
    # paper Sec. V: 200 trajectories, 10 users, 5 per target each (here 50 per bowl, 10 subjects)
    people = parse_population(args.population)
    print(f"people: {args.subjects} subjects drawn from population {args.population!r}")
    clean = synthesize(
        "handover",
        n_per_class=50,
        subjects=args.subjects,
        sensor=None,
        seed=args.seed,
        population=people,
    )
    print_halfway_detours(clean.layout)
    n = len(clean)
    order = np.random.default_rng(args.seed).permutation(n)
    folds = [order[: n // 10]] if args.folds == 1 else np.array_split(order, args.folds)
    folds = folds[: args.max_folds] if args.max_folds else folds
    results, ceiling = run_folds(args, cfg, clean, folds)
    summary = print_tables(results, ceiling, folds)
    print_targets(results, summary, args.sensors)
    plot(results, summary, ceiling, args, len(folds))


if __name__ == "__main__":
    main()
