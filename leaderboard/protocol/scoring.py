"""From streamed beliefs to a task's scores: fronts, forecast errors and the `TaskResult`.

Per seed, the runner keeps a `SeedScores`: the offline result of `leaderboard.protocol.offline.
evaluate_offline`, the beliefs the sandbox streamed (the accuracy–decision-time front is read
off them: first frame whose top probability reaches each of `FRONT_THRESHOLDS`), the update
latencies, the forecast errors and the online episodes. `task_result` pools the seeds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from human_models.data import ReachDataset
from leaderboard.protocol.commit_score import Episode, OnlineResult
from leaderboard.protocol.data import TaskData
from leaderboard.protocol.offline import M4_FRACTIONS, OfflineResult, tie_correct
from leaderboard.protocol.reliability import Reliability
from leaderboard.protocol.suites import FRONT_THRESHOLDS, Task
from leaderboard.protocol.task_results import FrontPoint, Latency, PerReach, TaskResult, mean_ci

if TYPE_CHECKING:
    from leaderboard.execution.cells import CellData

#: every k-th forecast is kept for MPJPE/FDE (memory)
FORECAST_STRIDE = 3
#: every k-th point of the accuracy curves is stored
CURVE_STRIDE = 5


def front(traces: Sequence[np.ndarray], test: ReachDataset) -> list[FrontPoint]:
    """Accuracy and decision time of a commit at the first frame whose top probability reaches
    each of `FRONT_THRESHOLDS` (0: the first frame); never reached: no commit, counted wrong,
    decision at the end of the reach."""
    rows = []
    for thr in FRONT_THRESHOLDS:
        corr, frac, secs = [], [], []
        for probs, tr in zip(traces, test, strict=True):
            t = tr.t - tr.t[0]
            f = t / t[-1] if t[-1] > 0 else np.ones_like(t)
            hit = np.flatnonzero(probs.max(axis=1) >= thr)
            j = int(hit[0]) if hit.size else None
            corr.append(0.0 if j is None else tie_correct(probs[j], tr.target))
            frac.append(1.0 if j is None else float(f[j]))
            secs.append(float(t[-1] if j is None else t[j]))
        rows.append(
            FrontPoint(
                thr, 100.0 * float(np.mean(corr)), float(np.mean(frac)), float(np.mean(secs))
            )
        )
    return rows


def front_auc(points: Sequence[FrontPoint]) -> float:
    """Area under the accuracy–decision-fraction front, %: the best accuracy reachable by each
    decision fraction f (0 before the earliest point), integrated over f in [0, 1]. The oracle
    scores 100, a predictor that is sure of a random target from the first frame 100/K."""
    pts = sorted((min(max(p.decision_fraction, 0.0), 1.0), p.accuracy) for p in points)
    area, best, prev = 0.0, 0.0, 0.0
    for f, acc in pts:
        area += best * (f - prev)
        best, prev = max(best, acc), f
    return area + best * (1.0 - prev)


def forecast_errors(
    forecasts: Sequence[Sequence[np.ndarray | None]], truth: ReachDataset, stride: int
) -> dict[str, float] | None:
    """MPJPE and FDE (metres) of `Belief.forecast` against the true future, when present.

    ``forecasts[r][i]`` is the forecast made after frame ``i * stride`` of reach r. It is
    compared with the true frames j+1..j+F that exist (F the forecast length); (F, 13, 3)
    forecasts against the joints, (F, 3) against the hand. MPJPE is the mean joint error over
    all compared frames, FDE the error at the last compared frame.
    """
    errs, finals = [], []
    for fcs, tr in zip(forecasts, truth, strict=True):
        for i, fc in enumerate(fcs):
            if fc is None:
                continue
            j = i * stride
            fc = np.asarray(fc)
            ref = tr.joints if fc.ndim == 3 else tr.hand
            if ref is None or (fc.ndim == 3 and fc.shape[1:] != ref.shape[1:]):
                continue
            fut = ref[j + 1 : j + 1 + fc.shape[0]]
            n = len(fut)
            if n == 0:
                continue
            d = np.linalg.norm(fc[:n] - fut, axis=-1)
            d = d.mean(axis=-1) if d.ndim == 2 else d
            errs.append(float(d.mean()))
            finals.append(float(d[-1]))
    if not errs:
        return None
    return {"mpjpe_m": float(np.mean(errs)), "fde_m": float(np.mean(finals))}


@dataclass
class SeedScores:
    """What one seed of a task produced (see the module docstring)."""

    seed: int
    data: TaskData | CellData  # a cell keeps only what pooling reads (`CellData`)
    offline: OfflineResult
    front: list[FrontPoint]
    update_ms: list[float]
    fit_s: float
    forecast: dict[str, float] | None = None
    episodes: list[Episode] = field(default_factory=list)
    policy: str | None = None
    online_note: str | None = None
    rule: dict[str, Any] | None = None

    @property
    def primary(self) -> np.ndarray:
        """(N,) per-reach primary score, %: mean accuracy at the M4 fractions."""
        off = self.offline
        return 100.0 * np.array(
            [np.mean(np.interp(M4_FRACTIONS, off.grid, c)) for c in off.curve_time]
        )


def _mean_front(fronts: Sequence[Sequence[FrontPoint]]) -> tuple[FrontPoint, ...]:
    out = []
    for i, thr in enumerate(FRONT_THRESHOLDS):
        rows = [f[i] for f in fronts]
        out.append(
            FrontPoint(
                thr,
                *(
                    float(np.mean([getattr(r, k) for r in rows]))
                    for k in ("accuracy", "decision_fraction", "decision_time_s")
                ),
            )
        )
    return tuple(out)


def reliability(runs: Sequence[SeedScores], keep: np.ndarray) -> Reliability | None:
    """The reliability diagram of the `keep` reaches (seeds concatenated); None when the
    offline results carry no reliability sums or `keep` holds no frame."""
    if any(r.offline.rel_count is None for r in runs):
        return None
    sums = [
        np.concatenate([getattr(r.offline, k) for r in runs])[keep]
        for k in ("rel_count", "rel_confidence", "rel_correct")
    ]
    return Reliability.of(*sums) if sums[0].sum() > 0 else None


def _online(task: Task, runs: Sequence[SeedScores]) -> tuple[OnlineResult | None, str | None]:
    episodes = [e for r in runs for e in r.episodes]
    policy = next((r.policy for r in reversed(runs) if r.policy is not None), None)
    note = next((r.online_note for r in reversed(runs) if r.online_note), None)
    if not episodes or policy is None:
        return None, note
    rules = [{"seed": r.seed, **r.rule} for r in runs if r.rule is not None]
    return OnlineResult.of(episodes, policy, rules), note


def task_result(
    task: Task,
    runs: Sequence[SeedScores],
    *,
    layout: Any,
    predictor_info: dict[str, Any],
    wall_s: float,
    phases_s: dict[str, float],
) -> TaskResult:
    """Pool the seeds of `task` into its `TaskResult` (CIs resample seeds, then reaches).

    `layout` is the data's `Layout` (a recorded task without one has a fitted layout)."""
    seeds_all = np.concatenate([[r.seed] * r.offline.n_reaches for r in runs])
    seen_all = np.concatenate([r.data.seen for r in runs]).astype(bool)
    person_all = np.concatenate([r.data.person_seen for r in runs]).astype(bool)
    prim_all = np.concatenate([r.primary for r in runs])
    m1_all = np.concatenate([100.0 * r.offline.final_correct for r in runs])
    keep = np.concatenate([r.data.primary for r in runs])  # the primary protocol's reaches
    seeds, seen, prim, m1 = seeds_all[keep], seen_all[keep], prim_all[keep], m1_all[keep]
    grid = np.asarray(runs[-1].offline.grid)
    ct = np.concatenate([r.offline.curve_time for r in runs])[keep]
    cd = np.concatenate([r.offline.curve_distance for r in runs])[keep]
    fcs = [r.forecast for r in runs if r.forecast is not None]
    online, note = _online(task, runs)
    both = bool((~seen).any() and seen.any())
    on_seen = ~keep  # the seen people's test reaches (none when no one is held out)
    mean_front = _mean_front([r.front for r in runs])

    def per(attr: str) -> np.ndarray:
        return np.concatenate([getattr(r.offline, attr) for r in runs])[keep]

    return TaskResult(
        task=task.name,
        layout=layout.name,
        n_targets=int(layout.n_targets),
        seeds=tuple(task.seeds),
        predictor_info=predictor_info,
        fit_s=tuple(r.fit_s for r in runs),
        wall_s=wall_s,
        phases_s=phases_s,
        primary=mean_ci(prim, seeds),
        m1=mean_ci(m1, seeds),
        m2=mean_ci(100.0 * per("time_correct"), seeds),
        m4={
            f"{int(100 * f)}%": mean_ci(np.array([np.interp(f, grid, c) for c in ct]), seeds, 100.0)
            for f in M4_FRACTIONS
        },
        nll=mean_ci(per("nll"), seeds),
        brier=mean_ci(per("brier"), seeds),
        latency=Latency.of([ms for r in runs for ms in r.update_ms]),
        curve_grid=grid[::CURVE_STRIDE],
        curve_time=ct.mean(axis=0)[::CURVE_STRIDE] * 100.0,
        curve_distance=cd.mean(axis=0)[::CURVE_STRIDE] * 100.0,
        front_offline=mean_front,
        front_auc=front_auc(mean_front),
        per_reach=PerReach(
            seed=tuple(int(s) for s in seeds_all),
            primary=tuple(float(v) for v in prim_all),
            m1=tuple(float(v) for v in m1_all),
            seen=tuple(bool(s) for s in seen_all),
            target=tuple(int(t) for r in runs for t in r.data.test.targets),
            person_seen=tuple(bool(s) for s in person_all),
        ),
        primary_seen_people=mean_ci(prim_all[on_seen], seeds_all[on_seen])
        if on_seen.any()
        else None,
        primary_seen=mean_ci(prim[seen], seeds[seen]) if both else None,
        primary_unseen=mean_ci(prim[~seen], seeds[~seen]) if both else None,
        forecast={k: float(np.mean([f[k] for f in fcs])) for k in ("mpjpe_m", "fde_m")}
        if fcs
        else None,
        reliability=reliability(runs, keep),
        online=online,
        online_note=note,
    )
