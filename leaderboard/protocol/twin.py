"""A recorded task's twin scored with the task's own protocol, and set beside the recording.

`twin_suite` turns each task of the ``recorded`` suite into the same task on the dataset's twin
(`human_models.twin`: the same people, targets and reach counts, synthesized on the fitted
layout at the recording's rate, through a tracker fitted to it), written as an ``.npz`` file
whose SHA-256 the task carries. Same seeds, same split, so each seed holds out the same people.
`compare` puts a predictor's early accuracy on new people on the twin beside the recorded one:
the mean absolute gap (points) and the Spearman rank correlation over predictors
(`scipy.stats.spearmanr`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from human_models.fileio import file_sha256
from human_models.population import Population
from human_models.twin import TWIN_SENSORS, Twin, make_twin
from leaderboard.protocol.suites import DATASET_PREFIX, RECORDED, Suite

#: The name of the twin suite (one task per recorded dataset).
TWIN_SUITE = "recorded_twin"
#: Predictors left out of the rank correlation: upper bounds and chance have no rank to agree on.
NOT_RANKED: tuple[str, ...] = ("oracle", "random")


def dataset_of(task_data: str) -> str:
    """The dataset name of a recorded task's ``data`` (``dataset:NAME``)."""
    if not task_data.startswith(DATASET_PREFIX):
        raise ValueError(f"not a public dataset task: {task_data!r}")
    return task_data[len(DATASET_PREFIX) :]


def write_twin(
    name: str, out: Path, *, population: Population | float | str | None = None, seed: int = 0
) -> Twin:
    """The twin of registered dataset `name` (its fetched, verified file), saved to `out`."""
    from human_models.datasets import load_dataset

    if name not in TWIN_SENSORS:
        raise ValueError(f"no twin tracker for dataset {name!r}; known: {sorted(TWIN_SENSORS)}")
    twin = make_twin(
        load_dataset(name), base_sensor=TWIN_SENSORS[name], population=population, seed=seed
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    twin.dataset.save(out)
    return twin


def twin_suite(paths: dict[str, Path], label: str = "default") -> Suite:
    """The ``recorded`` tasks of the datasets in `paths` (name -> twin ``.npz``) on their twins;
    `label` (the population) goes into the version and the task descriptions."""
    tasks = []
    for task in RECORDED.tasks:
        name = dataset_of(task.data or "")
        if name in paths:
            path = paths[name]
            tasks.append(
                dataclasses.replace(
                    task,
                    name=f"{name}_twin",
                    data=str(path),
                    data_sha256=file_sha256(path),
                    description=f"twin of {task.name} ({label} population): {task.description}",
                )
            )
    if not tasks:
        raise ValueError(f"no recorded task for {sorted(paths)}; known: {RECORDED.task_names}")
    return Suite(TWIN_SUITE, f"{RECORDED.version}+{label}", tuple(tasks), RECORDED.description)


def early(record: dict[str, Any], task: str, seen: bool = False) -> float:
    """A record's early accuracy (%) on `task`: new people, or the seen people's column."""
    t = record["tasks"].get(task) or {}
    key = "primary_seen_people" if seen else "primary"
    value = (t.get(key) or {}).get("mean")
    return float(value) if value is not None else math.nan


@dataclass(frozen=True)
class Comparison:
    """Twin against recorded on one dataset (early accuracy %, per predictor in rank order).

    Attributes:
        dataset: the dataset name.
        predictors: the predictors scored on both.
        twin, recorded: (P,) new-people early accuracy.
        twin_seen, recorded_seen: (P,) seen-people early accuracy.
        mean_gap: mean |twin - recorded| over the ranked predictors (points).
        spearman: Spearman rank correlation over the ranked predictors.
    """

    dataset: str
    predictors: tuple[str, ...]
    twin: np.ndarray
    recorded: np.ndarray
    twin_seen: np.ndarray
    recorded_seen: np.ndarray
    mean_gap: float
    spearman: float


def compare(
    twin_records: Sequence[dict[str, Any]], recorded_records: Sequence[dict[str, Any]], name: str
) -> Comparison:
    """The `Comparison` of dataset `name` from the twin suite's and the recorded suite's records
    (the newest record of each predictor on each; `NOT_RANKED` are shown, not ranked).

    Raises:
        ValueError: fewer than 3 ranked predictors scored on both.
    """
    twin_task = f"{name}_twin"
    twin = _newest(twin_records, twin_task)
    return _against_recorded(
        name,
        {p: early(r, twin_task) for p, r in twin.items()},
        {p: early(r, twin_task, seen=True) for p, r in twin.items()},
        recorded_records,
    )


def board_compare(
    board_records: Sequence[dict[str, Any]],
    suite: Suite,
    recorded_records: Sequence[dict[str, Any]],
    name: str,
) -> Comparison:
    """A synthesized board against recorded dataset `name`: each predictor's early accuracy,
    the mean over `suite`'s tasks (its newest record of that suite name and version), beside
    the recorded task's; the new people's and the seen people's columns.

    Raises:
        ValueError: fewer than 3 ranked predictors scored on both.
    """
    first = suite.tasks[0].name
    mine = [r for r in board_records if _of_suite(r, suite)]
    board = _newest(mine, first)
    tasks = suite.task_names

    def mean(rec: dict[str, Any], seen: bool) -> float:
        values = [early(rec, t, seen) for t in tasks]
        return float(np.nanmean(values)) if not all(map(math.isnan, values)) else math.nan

    new = {p: mean(r, False) for p, r in board.items()}
    seen = {p: mean(r, True) for p, r in board.items()}
    return _against_recorded(name, new, seen, recorded_records)


def _of_suite(record: dict[str, Any], suite: Suite) -> bool:
    s = record.get("suite") or {}
    return bool(s.get("name") == suite.name and s.get("version") == suite.version)


def _against_recorded(
    name: str,
    new: dict[str, float],
    seen: dict[str, float],
    recorded_records: Sequence[dict[str, Any]],
) -> Comparison:
    """The `Comparison` of synthesized scores `new` / `seen` (predictor -> %) with the recorded
    task of dataset `name`."""
    from scipy.stats import spearmanr

    rec_task = f"{name}_new_people"
    rec = _newest(recorded_records, rec_task)
    names = sorted(set(new) & set(rec), key=lambda p: -early(rec[p], rec_task))
    names = [p for p in names if not math.isnan(new[p])]
    ranked = [p for p in names if p not in NOT_RANKED]
    if len(ranked) < 3:
        raise ValueError(
            f"{name}: {len(ranked)} predictor(s) scored on both the synthesized people and the "
            "recording; run both suites with the same predictors first"
        )
    t = np.array([new[p] for p in names])
    r = np.array([early(rec[p], rec_task) for p in names])
    ts = np.array([seen[p] for p in names])
    rs = np.array([early(rec[p], rec_task, seen=True) for p in names])
    keep = np.array([p not in NOT_RANKED for p in names])
    rho = float(spearmanr(t[keep], r[keep]).statistic)
    gap = float(np.mean(np.abs(t[keep] - r[keep])))
    return Comparison(name, tuple(names), t, r, ts, rs, gap, rho)


def _newest(records: Sequence[dict[str, Any]], task: str) -> dict[str, dict[str, Any]]:
    """Predictor name -> its newest ok record holding `task`."""
    out: dict[str, dict[str, Any]] = {}
    for rec in sorted(records, key=lambda r: r.get("created_utc", "")):
        if rec.get("status") != "failed" and task in rec.get("tasks", {}):
            out[rec["name"]] = rec
    return out


def comparison_markdown(comp: Comparison, label: str = "twin") -> str:
    """One dataset's comparison as a Markdown table and its summary line (`label` names the
    synthesized side)."""
    lines = [
        f"| predictor | recorded new | {label} new | gap | recorded seen | {label} seen |",
        "|---|---|---|---|---|---|",
    ]
    rows = zip(
        comp.predictors, comp.recorded, comp.twin, comp.recorded_seen, comp.twin_seen, strict=True
    )
    for p, r, t, rs, ts in rows:
        mark = " *(not ranked)*" if p in NOT_RANKED else ""
        lines.append(f"| {p}{mark} | {r:.1f} | {t:.1f} | {t - r:+.1f} | {rs:.1f} | {ts:.1f} |")
    lines += [
        "",
        f"`{comp.dataset}`: mean |{label} - recorded| {comp.mean_gap:.1f} points, Spearman "
        f"{comp.spearman:.2f} over {sum(p not in NOT_RANKED for p in comp.predictors)} "
        "predictors (new people).",
    ]
    return "\n".join(lines)


def per_seed_early(record: dict[str, Any], task: str) -> dict[int, float]:
    """Seed -> early accuracy (%) on the new people of `task` (the per-reach scores)."""
    per = (record["tasks"].get(task) or {}).get("per_reach") or {}
    scores = np.asarray(per.get("primary", []), dtype=np.float64)
    seeds = np.asarray(per.get("seed", []))
    new = ~np.asarray(per.get("person_seen", []), dtype=bool)
    return {int(s): float(np.mean(scores[new & (seeds == s)])) for s in np.unique(seeds[new])}


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m leaderboard.protocol.twin RECORDED [TWIN ...] [--board SUITE RESULTS]``: the
    comparison tables of every dataset from stored results folders (the recorded suite's, each
    twin suite's, and a synthesized board's, e.g. ``--board standard docs/board/results``)."""
    import argparse

    from leaderboard.protocol.store import load_results
    from leaderboard.protocol.suites import get_suite

    ap = argparse.ArgumentParser(prog="python -m leaderboard.protocol.twin")
    ap.add_argument("recorded", help="results folder of the recorded suite")
    ap.add_argument("twins", nargs="*", help="results folders of twin suites")
    ap.add_argument(
        "--board", nargs=2, action="append", default=[], metavar=("SUITE[:VERSION]", "RESULTS")
    )
    try:
        args = ap.parse_args(argv)
    except SystemExit as exc:  # usage errors: argparse's message, then status 2 returned
        return int(exc.code or 0)
    recorded, _ = load_results(args.recorded)
    names = [dataset_of(task.data or "") for task in RECORDED.tasks]
    for folder in args.twins:
        twins, _ = load_results(folder)
        for name in names:
            print(f"\n### `{name}`: twin results {folder}\n")
            print(comparison_markdown(compare(twins, recorded, name)))
    for spec, folder in args.board:  # SUITE or SUITE:VERSION (an earlier version's records)
        suite_name, _, version = spec.partition(":")
        suite = get_suite(suite_name)
        suite = dataclasses.replace(suite, version=version or suite.version)
        board, _ = load_results(folder)
        for name in names:
            print(f"\n### `{name}`: the {suite.name} board v{suite.version}, {folder}\n")
            comp = board_compare(board, suite, recorded, name)
            print(comparison_markdown(comp, f"{suite.name} v{suite.version}"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
