"""Task-level priors over targets (PFT's P(t | T(a)), Pérez-D'Arpino & Shah 2015, Eq. 5).

`TaskPrior` is a first-order Markov model over targets: ``P(next target | previous targets)``,
fitted from task sequences or built from a layout's procedure. `synthetic_prior` is the PFT
study's task-level predictor of a given hit rate (Sec. V-C).
"""

from __future__ import annotations

import itertools
from collections import defaultdict
from collections.abc import Sequence

import numpy as np

from human_models.data import ReachDataset
from human_models.layouts import Layout


def procedure_sample(layout: Layout, rng: np.random.Generator, p_follow: float) -> list[int]:
    """One task sequence: step i is ``layout.procedure[i]`` with probability `p_follow`, else a
    uniformly drawn other target (a person deviating from the procedure)."""
    if not 0.0 <= p_follow <= 1.0:
        raise ValueError(f"p_follow must be in [0, 1], got {p_follow}")
    out = []
    k = layout.n_targets
    for planned in layout.procedure:
        if rng.uniform() < p_follow:
            out.append(int(planned))
        else:
            others = [j for j in range(k) if j != planned]
            out.append(int(rng.choice(others)))
    return out


class TaskPrior:
    """First-order Markov model over K targets.

    Args:
        transition: (K, K) row-stochastic matrix, ``transition[i, j] = P(next = j | last = i)``.
        initial: (K,) distribution of the first target of a sequence.
    """

    def __init__(self, transition: np.ndarray, initial: np.ndarray) -> None:
        tr = np.asarray(transition, dtype=np.float64)
        init = np.asarray(initial, dtype=np.float64)
        k = init.size
        if tr.shape != (k, k):
            raise ValueError(f"transition must be ({k}, {k}), got {tr.shape}")
        if np.any(tr < 0) or np.any(init < 0):
            raise ValueError("probabilities must be non-negative")
        if not np.allclose(tr.sum(axis=1), 1.0) or not np.isclose(init.sum(), 1.0):
            raise ValueError("transition rows and initial must each sum to 1")
        self.transition = tr
        self.initial = init

    @property
    def n_targets(self) -> int:
        """K, the number of targets."""
        return int(self.initial.size)

    def probs(self, previous: Sequence[int]) -> np.ndarray:
        """(K,) ``P(target | previous targets)``: the initial distribution for an empty history,
        else the transition row of the last target."""
        if len(previous) == 0:
            return self.initial.copy()
        last = int(previous[-1])
        if not 0 <= last < self.n_targets:
            raise ValueError(f"previous target {last} out of range 0..{self.n_targets - 1}")
        return self.transition[last].copy()

    @classmethod
    def fit(
        cls, sequences: Sequence[Sequence[int]], n_targets: int, *, alpha: float = 1.0
    ) -> TaskPrior:
        """Maximum a-posteriori transition counts with an additive (Laplace) pseudo-count
        `alpha` per cell."""
        if alpha < 0:
            raise ValueError(f"alpha must be >= 0, got {alpha}")
        counts = np.full((n_targets, n_targets), float(alpha))
        first = np.full(n_targets, float(alpha))
        for seq in sequences:
            if len(seq) == 0:
                continue
            first[seq[0]] += 1
            for a, b in itertools.pairwise(seq):
                counts[a, b] += 1
        counts[counts.sum(axis=1) == 0] = 1.0  # unseen rows: uniform
        if first.sum() == 0:
            first[:] = 1.0
        return cls(counts / counts.sum(axis=1, keepdims=True), first / first.sum())

    @classmethod
    def fit_dataset(cls, dataset: ReachDataset, *, alpha: float = 1.0) -> TaskPrior:
        """Fit from the task sequences of a dataset (``meta['sequence']`` / ``meta['step']``)."""
        return cls.fit(
            list(task_sequences(dataset).values()), dataset.layout.n_targets, alpha=alpha
        )

    @classmethod
    def from_procedure(
        cls, procedure: Sequence[int], n_targets: int, *, p_follow: float = 0.8
    ) -> TaskPrior:
        """The Markov model of following `procedure` with probability `p_follow` (the first-order
        approximation of `procedure_sample`)."""
        steps = [list(procedure)]
        prior = cls.fit(steps, n_targets, alpha=0.0)
        off = (1.0 - p_follow) / max(n_targets - 1, 1)
        tr = p_follow * prior.transition + off * (1.0 - prior.transition)
        tr = tr / tr.sum(axis=1, keepdims=True)
        init = np.full(n_targets, off)
        init[procedure[0]] = p_follow
        return cls(tr, init / init.sum())


def _steps(dataset: ReachDataset) -> dict[int, list[tuple[int, int]]]:
    """Sequence id -> (step, target) of the reaches that carry ``meta['sequence']``."""
    steps: dict[int, list[tuple[int, int]]] = defaultdict(list)
    for tr in dataset:
        if "sequence" in tr.meta:
            steps[int(tr.meta["sequence"])].append((int(tr.meta.get("step", 0)), tr.target))
    return steps


def task_sequences(dataset: ReachDataset) -> dict[int, list[int]]:
    """Sequence id -> targets in step order, for reaches that carry ``meta['sequence']``."""
    return {s: [k for _, k in sorted(v)] for s, v in sorted(_steps(dataset).items())}


def sequence_priors(dataset: ReachDataset, prior: TaskPrior) -> np.ndarray:
    """(N, K) prior of every reach given the earlier targets of its sequence (uniform for reaches
    outside a sequence)."""
    k = dataset.layout.n_targets
    history = _steps(dataset)
    out = np.full((len(dataset), k), 1.0 / k)
    for i, tr in enumerate(dataset):
        if "sequence" not in tr.meta:
            continue
        step = int(tr.meta.get("step", 0))
        earlier = [t for s, t in sorted(history[int(tr.meta["sequence"])]) if s < step]
        out[i] = prior.probs(earlier)
    return out


def synthetic_prior(
    true_target: int, n_targets: int, hit_rate: float, rng: np.random.Generator
) -> np.ndarray:
    """A task-level predictor of a given hit rate (PFT Sec. V-C).

    Its top choice is the true target with probability `hit_rate` (else a uniformly drawn wrong
    one); it is calibrated: mass `hit_rate` on its choice, the rest spread evenly.
    """
    if not 0.0 < hit_rate < 1.0:
        raise ValueError(f"hit_rate must be in (0, 1), got {hit_rate}")
    if rng.uniform() < hit_rate:
        choice = true_target
    else:
        choice = int(rng.choice([j for j in range(n_targets) if j != true_target]))
    top = max(hit_rate, 1.0 / n_targets)  # never rank the choice below the others
    p = np.full(n_targets, (1.0 - top) / (n_targets - 1))
    p[choice] = top
    return p
