"""Every seed predictor on a recorded-format layout, tried as a new user would, cross-person.

Protocol: reaches of a 6-target scene (``table6``: one start, six targets on an arc, our
geometry; or ``assembly``, whose reaches are chained, each starting where the last one ended)
are synthesized for six subjects (sensor ``kinect30``, 20 reaches per target), written to a CSV
file in the recorded format WITHOUT their layout (hand and the 13 joints, target index,
subject; no start label), read back with `human_models.recorded.load_recorded`, which fits a
layout to them, and split by subject (`ReachDataset.split_indices("subject")`, two of the six
held out). Every predictor is fitted on the training subjects and scored on the held-out ones
by `leaderboard.protocol.offline.evaluate_offline` (early accuracy: the mean tie-aware accuracy at
20/40/60/80 % of the reach by time, in %).

Two frames: ``robot`` (the file in the scene's own frame, metres) and ``moved`` (every position
rotated by `MOVED_YAW_RAD` about z, shifted by `MOVED_OFFSET_M` and written in centimetres, as
a motion-capture frame away from the robot's would be; read with ``units="cm"``).

Run (2 cores, one thread):

    python scripts/experiments_recorded.py --seed 0

prints one table row per scene, frame, predictor and preset (results: docs/results_recorded.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import math
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from baselines.registry import make
from human_models import JOINT_NAMES, Layout, ReachDataset, get_layout
from human_models.fileio import atomic_write
from human_models.layouts import clear_goals
from human_models.recorded import load_recorded
from human_models.synthesis import synthesize
from leaderboard.protocol.offline import M4_FRACTIONS, evaluate_offline

#: the moved frame: a rotation about z (rad), then a shift (m); positions written in cm
MOVED_YAW_RAD = 2.0
MOVED_OFFSET_M = (1.30, -0.70, 0.05)
SEED_PREDICTORS = ("pft", "gmm", "hint", "medirl", "fst_trans")
#: the person-invariant options (start-relative positions)
INVARIANT = ("pft:features=hand_start", "gmm:features=hand_start", "hint:inputs=hand_start")
REFERENCES = ("nearest_direction", "constant_velocity", "random")


def _cell(v: float) -> str:
    return "" if math.isnan(v) else repr(float(v))


def write_recorded_csv(
    ds: ReachDataset,
    path: Path,
    *,
    yaw_rad: float = 0.0,
    offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
    scale: float = 1.0,
) -> Path:
    """Write `ds` as a recorded CSV (no layout, no start label): positions rotated by `yaw_rad`
    about z, shifted by `offset_m` (m), then multiplied by `scale` (file units per metre)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    off = np.asarray(offset_m, dtype=np.float64)
    cols = ["trajectory", "t", "hand_x", "hand_y", "hand_z", "target", "subject"]
    cols += [f"{j}_{a}" for j in JOINT_NAMES for a in "xyz"]
    lines = [",".join(cols)]
    for i, tr in enumerate(ds):
        hand = (tr.hand @ rot.T + off) * scale
        joints = (tr.joints @ rot.T + off) * scale if tr.joints is not None else None
        for f in range(len(tr)):
            row = [f"r{i}", repr(float(tr.t[f]))] + [_cell(v) for v in hand[f]]
            row += [str(tr.target), tr.subject]
            if joints is not None:
                row += [_cell(v) for v in joints[f].ravel()]
            else:
                row += [""] * (3 * len(JOINT_NAMES))
            lines.append(",".join(row))
    atomic_write(path, "\n".join(lines) + "\n")
    return path


def table6_layout() -> Layout:
    """A 6-target table (our geometry): the middle start of ``sort_bins`` and six targets on an
    arc 35 cm from it, from -60° to 60°, each with a 3 cm radius."""
    base = get_layout("sort_bins")
    start = base.starts[1]
    ang = np.radians(np.linspace(-60.0, 60.0, 6))
    targets = start + 0.35 * np.column_stack([np.cos(ang), np.sin(ang), np.zeros(6)])
    return dataclasses.replace(
        base,
        name="table6",
        targets=targets,
        target_names=tuple(f"t{k}" for k in range(6)),
        target_radius_m=np.full(6, 0.03),
        starts=start[None],
        start_radius_m=0.02,
        human_bases=base.human_bases[1:2],
        robot_goals=clear_goals(targets, start[None], targets, 0.25),
    )


def recorded_dataset(
    scene: str, frame: str, seed: int, folder: Path, subjects: int = 6
) -> ReachDataset:
    """The reaches of `scene` (``assembly`` or ``table6``) by `subjects` subjects through a
    recorded CSV in `frame` (``robot`` or ``moved``), loaded with a fitted layout."""
    layout = table6_layout() if scene == "table6" else get_layout(scene)
    ds = synthesize(layout, n_per_class=20, subjects=subjects, sensor="kinect30", seed=seed)
    if frame == "robot":
        return load_recorded(write_recorded_csv(ds, folder / f"{scene}_robot.csv"))
    path = write_recorded_csv(
        ds,
        folder / f"{scene}_moved.csv",
        yaw_rad=MOVED_YAW_RAD,
        offset_m=MOVED_OFFSET_M,
        scale=100.0,
    )
    return load_recorded(path, units="cm")


def parse_entry(entry: str) -> tuple[str, dict[str, str]]:
    """``name`` or ``name:key=value,...`` (string options) -> (name, options)."""
    name, _, rest = entry.partition(":")
    opts = dict(kv.split("=", 1) for kv in rest.split(",") if kv)
    return name, opts


def early_accuracy(
    entry: str, preset: str | None, train: ReachDataset, test: ReachDataset
) -> float:
    """Early accuracy (%) of predictor `entry` (`parse_entry`; `preset`) fitted on `train`,
    scored on `test`."""
    name, opts = parse_entry(entry)
    pred = make(name, preset=preset, **opts)
    if "progress" in pred.config_cls.__dataclass_fields__:
        pred = make(name, preset=preset, progress=False, **opts)
    pred.fit(train)
    res = evaluate_offline(pred, test, pass_start=False)
    return float(np.mean(res.accuracy_at(M4_FRACTIONS)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--scenes", nargs="+", default=["table6", "assembly"])
    ap.add_argument("--frames", nargs="+", default=["robot", "moved"], choices=["robot", "moved"])
    ap.add_argument(
        "--predictors",
        nargs="+",
        default=[*SEED_PREDICTORS, *INVARIANT, *REFERENCES],
        help="name or name:key=value,... (string options)",
    )
    ap.add_argument("--presets", nargs="+", default=["tiny", "default"])
    args = ap.parse_args()
    torch.set_num_threads(1)
    print("| scene | frame | predictor | preset | early acc. % | fit+score s |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for scene, frame in itertools.product(args.scenes, args.frames):
            ds = recorded_dataset(scene, frame, args.seed, Path(tmp))
            tr_idx, te_idx = ds.split_indices("subject", seed=args.seed, test_fraction=1 / 3)
            train, test = ds.subset(tr_idx), ds.subset(te_idx)
            for name in args.predictors:
                presets = ["default"] if name in REFERENCES else args.presets
                for preset in presets:
                    t0 = time.perf_counter()
                    acc = early_accuracy(name, None if preset == "default" else preset, train, test)
                    dt = time.perf_counter() - t0
                    print(
                        f"| {scene} | {frame} | {name} | {preset} | {acc:.1f} | {dt:.0f} |",
                        flush=True,
                    )


if __name__ == "__main__":
    main()
