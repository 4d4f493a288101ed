"""The data of one task seed, built in the parent (labels never leave it).

`prepare_task` synthesizes the clean reaches (the truth the envs replay), applies the task's
sensor with a seeded RNG (the observations the predictor sees), splits them, subsamples the test
reaches and fits the task-level priors. Deterministic in (task, seed) and cached per process.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from human_models.data import ReachDataset
from leaderboard.suites import Task


@dataclass
class TaskData:
    """One seed of a task.

    Attributes:
        train: the training split (observed).
        test: the test reaches as the sensor observed them.
        test_truth: the same test reaches, true motion (what the envs replay).
        priors: per test reach its task-level prior (K,) (``prior="sequence"`` tasks), or None.
        seen: (N_test,) True where the reach's target has training reaches.
    """

    train: ReachDataset
    test: ReachDataset
    test_truth: ReachDataset
    priors: list[np.ndarray] | None
    seen: np.ndarray


def _split(ds: ReachDataset, task: Task, seed: int) -> tuple[np.ndarray, np.ndarray]:
    sp = task.split
    if sp.kind == "target+random":
        tr, te = ds.split_indices("target", seed=seed, test_fraction=sp.test_fraction)
        sub = ds.subset(tr)
        tr2, te2 = sub.split_indices("random", seed=seed, n_train_per_class=sp.n_train_per_class)
        return np.sort(tr[tr2]), np.sort(np.concatenate([te, tr[te2]]))
    kw: dict[str, Any] = {"seed": seed, "test_fraction": sp.test_fraction}
    if sp.kind == "random" and sp.n_train_per_class is not None:
        kw["n_train_per_class"] = sp.n_train_per_class
    return ds.split_indices(sp.kind, **kw)


def _observe(task: Task, seed: int) -> tuple[ReachDataset, ReachDataset]:
    """(truth, observed): the task's recorded data (both), or synthesized reaches and their
    sensor observation (one RNG per reach, spawned from ``[seed, 0x5E45]``)."""
    from human_models.layouts import get_layout
    from human_models.sensors import apply_sensor, get_sensor
    from human_models.synthesis import synthesize

    if task.data is not None:
        from human_models.recorded import load_recorded

        full = load_recorded(task.data, layout=task.layout or None)
        return full, full
    preset = get_sensor(task.sensor)
    rate = preset.rate_hz or get_layout(task.layout).rate_hz
    truth = synthesize(task.layout, task.n_per_class, task.subjects, None, seed, rate_hz=rate)
    if preset.name == "none":
        return truth, truth
    ss = np.random.SeedSequence([seed, 0x5E45])
    rngs = [np.random.default_rng(c) for c in ss.spawn(len(truth))]
    observed = ReachDataset(
        [apply_sensor(tr, preset, r) for tr, r in zip(truth, rngs, strict=True)],
        truth.layout,
        {**truth.meta, "sensor": preset.name},
    )
    return truth, observed


def _prepare(task: Task, seed: int) -> TaskData:
    from human_models.prior import TaskPrior, sequence_priors

    truth, observed = _observe(task, seed)
    tr_idx, te_idx = _split(observed, task, seed)
    if task.max_test is not None and te_idx.size > task.max_test:
        rng = np.random.default_rng([seed, 0x7E57])
        te_idx = np.sort(rng.choice(te_idx, task.max_test, replace=False))
    train, test = observed.subset(tr_idx), observed.subset(te_idx)
    priors = None
    if task.prior == "sequence":
        prior = TaskPrior.fit_dataset(train)
        priors = list(sequence_priors(observed, prior)[te_idx])
    seen = np.isin(test.targets, np.unique(train.targets))
    return TaskData(train, test, truth.subset(te_idx), priors, seen)


@lru_cache(maxsize=8)
def _prepare_cached(task_json: str, seed: int) -> TaskData:
    return _prepare(Task.from_dict(json.loads(task_json)), seed)


def prepare_task(task: Task, seed: int) -> TaskData:
    """The data of `task` for `seed` (cached per process; deterministic). Shared: do not
    mutate it."""
    return _prepare_cached(json.dumps(task.to_dict(), sort_keys=True), seed)
