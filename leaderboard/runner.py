"""Run predictors on a suite: fit on each task's training split, score offline and online.

For every (predictor, task, seed) the runner

1. builds the task's data in the parent (`prepare_task`): synthesized clean reaches, the sensor
   applied with a seeded RNG (the observations), the split, the task-level priors;
2. starts the predictor in a sandbox (`leaderboard.sandbox`), sends it the training split and
   fits it there;
3. scores it offline with `leaderboard.offline.evaluate_offline` on the sandbox handle (labels
   stay in the parent; the update latency is the one measured inside the child);
4. turns the streamed beliefs into an accuracy–decision-time front (first frame whose top
   probability reaches each of `FRONT_THRESHOLDS`);
5. runs it online in the task's env (`reach_envs`), replaying test reaches (true motion for the
   physics, the sensor's observation for the predictor) under `ThresholdCommit` at each of the
   task's thresholds; the operating threshold gives decision time, correct and conflict rates,
   reward and the tolerance index (TI).

Aggregates carry 95 % percentile-bootstrap CIs over reaches and seeds (`bootstrap_ci`: seeds
resampled, then reaches within each seed). The primary score is `suites.PRIMARY_DOC`. A latency
flag is raised when the 95th percentile of the update latency exceeds `LATENCY_BUDGET_MS` (one
frame at 120 Hz).
"""

from __future__ import annotations

import concurrent.futures as cf
import datetime as _dt
import math
import multiprocessing as mp
import platform
import sys
import time
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from human_models.data import ReachDataset
from leaderboard.sandbox import FactorySpec, Limits, SandboxedPredictor, SubmissionFailure
from leaderboard.suites import FRONT_THRESHOLDS, PRIMARY_DOC, PRIMARY_SCORE, Suite, Task

RESULT_SCHEMA = "reach-envs/leaderboard-result"
RESULT_SCHEMA_VERSION = 1
#: one frame at 120 Hz (the Vicon rate of PFT), milliseconds
LATENCY_BUDGET_MS = 1000.0 / 120.0
#: M4 fractions (PFT Sec. V-D) averaged by the primary score
PRIMARY_FRACTIONS: tuple[float, ...] = (0.2, 0.4, 0.6, 0.8)
N_BOOT = 1000
#: every k-th forecast is kept for MPJPE/FDE (memory)
FORECAST_STRIDE = 3

#: built-in predictors that are reference rows, not baselines
REFERENCE_ROWS: dict[str, str] = {"oracle": "upper bound", "random": "chance"}
#: every built-in predictor the quick/standard runs include by default, in board order
BUILTIN_PREDICTORS: tuple[str, ...] = (
    "pft",
    "gmm",
    "hint",
    "medirl",
    "fst_trans",
    "ltd_gcn",
    "zero_velocity",
    "constant_velocity",
    "nearest_direction",
    "random",
    "oracle",
)


@dataclass(frozen=True)
class Entry:
    """One row of the board: a display name and how to build the predictor.

    Attributes:
        name: display name.
        spec: factory; for built-ins ``builtin:NAME`` (task options are added per task).
        kind: ``builtin`` or ``submission``.
    """

    name: str
    spec: FactorySpec
    kind: str = "submission"

    @property
    def reference(self) -> str | None:
        b = self.spec.builtin_name
        return REFERENCE_ROWS.get(b) if b else None

    def spec_for(self, task: Task) -> FactorySpec:
        """The factory for `task`: built-ins get the task's config choice and options."""
        b = self.spec.builtin_name
        if b is None:
            return self.spec
        return FactorySpec(
            self.spec.target,
            {**self.spec.options, **task.options_for(b)},
            tiny=task.config == "tiny",
        )

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "kind": self.kind, "reference": self.reference,
                **self.spec.to_dict()}  # fmt: skip


def builtin_entries(names: Sequence[str] | None = None) -> list[Entry]:
    """Entries of the built-in predictors (default `BUILTIN_PREDICTORS` that are registered)."""
    import baselines.base as base
    from leaderboard.sandbox import _import_builtins

    _import_builtins()
    avail = set(base.available())
    if names is None:
        names = [n for n in BUILTIN_PREDICTORS if n in avail]
    unknown = [n for n in names if n not in avail]
    if unknown:
        raise ValueError(f"unknown predictor(s) {unknown}; available: {sorted(avail)}")
    return [Entry(n, FactorySpec.builtin(n), "builtin") for n in names]


# -- data ------------------------------------------------------------------------------------------


@dataclass
class TaskData:
    """One seed of a task: training split, test observations and truth, priors, seen flags."""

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


def _prepare(task: Task, seed: int) -> TaskData:
    from human_models.prior import TaskPrior, sequence_priors
    from human_models.sensors import apply_sensor, get_sensor
    from human_models.synthesis import synthesize

    if task.data is not None:
        from human_models.recorded import load_recorded

        full = load_recorded(task.data, layout=task.layout or None)
        truth = observed = full
    else:
        preset = get_sensor(task.sensor)
        from human_models.layouts import get_layout

        rate = preset.rate_hz or get_layout(task.layout).rate_hz
        truth = synthesize(task.layout, task.n_per_class, task.subjects, None, seed, rate_hz=rate)
        if preset.name == "none":
            observed = truth
        else:
            ss = np.random.SeedSequence([seed, 0x5E45])
            rngs = [np.random.default_rng(c) for c in ss.spawn(len(truth))]
            observed = ReachDataset(
                [apply_sensor(tr, preset, r) for tr, r in zip(truth, rngs, strict=True)],
                truth.layout,
                {**truth.meta, "sensor": preset.name},
            )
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
    import json

    return _prepare(task_from_dict(json.loads(task_json)), seed)


def prepare_task(task: Task, seed: int) -> TaskData:
    """The data of `task` for `seed` (cached per process; deterministic)."""
    import json

    return _prepare_cached(json.dumps(task.to_dict(), sort_keys=True), seed)


def task_from_dict(d: dict[str, Any]) -> Task:
    from leaderboard.suites import OnlineSpec, SplitSpec

    d = dict(d)
    d["seeds"] = tuple(d["seeds"])
    d["split"] = SplitSpec(**d["split"])
    on = dict(d["online"])
    on["thresholds"] = tuple(on["thresholds"])
    d["online"] = OnlineSpec(**on)
    return Task(**d)


# -- statistics ------------------------------------------------------------------------------------


def bootstrap_ci(
    values: np.ndarray,
    groups: np.ndarray | None = None,
    *,
    n_boot: int = N_BOOT,
    seed: int = 0,
    level: float = 0.95,
) -> tuple[float, float]:
    """Percentile bootstrap CI of the mean of `values`, resampling `groups` (seeds) and then
    items within each drawn group. NaN values are ignored; fewer than 2 values give (mean, mean).
    """
    v = np.asarray(values, dtype=np.float64)
    g = np.zeros(v.size, dtype=np.int64) if groups is None else np.asarray(groups)
    ok = np.isfinite(v)
    v, g = v[ok], g[ok]
    if v.size == 0:
        return (math.nan, math.nan)
    if v.size < 2:
        return (float(v.mean()), float(v.mean()))
    rng = np.random.default_rng(seed)
    members = [v[g == u] for u in np.unique(g)]
    stats = np.empty(n_boot)
    for b in range(n_boot):
        pick = rng.integers(len(members), size=len(members))
        parts = [members[i][rng.integers(members[i].size, size=members[i].size)] for i in pick]
        stats[b] = np.concatenate(parts).mean()
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(stats, [a, 1.0 - a])
    return (float(lo), float(hi))


def bootstrap_replicates(
    values: np.ndarray, groups: np.ndarray, *, n_boot: int = N_BOOT, seed: int = 0
) -> np.ndarray:
    """(n_boot,) bootstrap replicates of the mean (as `bootstrap_ci`), for combining tasks."""
    v = np.asarray(values, dtype=np.float64)
    g = np.asarray(groups)
    ok = np.isfinite(v)
    v, g = v[ok], g[ok]
    rng = np.random.default_rng(seed)
    members = [v[g == u] for u in np.unique(g)]
    out = np.empty(n_boot)
    for b in range(n_boot):
        pick = rng.integers(len(members), size=len(members))
        out[b] = np.concatenate(
            [members[i][rng.integers(members[i].size, size=members[i].size)] for i in pick]
        ).mean()
    return out


def _tie_correct(p: np.ndarray, target: int) -> float:
    top = p.max()
    ties = p >= top - 1e-12 * max(1.0, top)
    return float(ties[target]) / float(ties.sum())


def _front(traces: list[np.ndarray], test: ReachDataset, min_fraction: float) -> list[dict]:
    """Accuracy and decision time of a commit at the first frame whose top probability reaches
    each threshold (never reached: no commit, counted wrong, decision fraction 1)."""
    rows = []
    for thr in FRONT_THRESHOLDS:
        corr, frac, secs = [], [], []
        for probs, tr in zip(traces, test, strict=True):
            t = tr.t - tr.t[0]
            f = t / t[-1] if t[-1] > 0 else np.ones_like(t)
            hit = np.flatnonzero((probs.max(axis=1) >= thr) & (f >= min_fraction))
            if hit.size:
                j = int(hit[0])
                corr.append(_tie_correct(probs[j], tr.target))
                frac.append(float(f[j]))
                secs.append(float(t[j]))
            else:
                corr.append(0.0)
                frac.append(1.0)
                secs.append(float(t[-1]))
        rows.append(
            {
                "threshold": thr,
                "accuracy": 100.0 * float(np.mean(corr)),
                "decision_fraction": float(np.mean(frac)),
                "decision_time_s": float(np.mean(secs)),
            }
        )
    return rows


def _forecast_errors(
    forecasts: list[list[np.ndarray | None]], truth: ReachDataset, stride: int
) -> dict[str, float] | None:
    """MPJPE and FDE (metres) of `Belief.forecast` against the true future, when present.

    A forecast made after frame j is compared with the true frames j+1..j+F that exist (F the
    forecast length); (F, 13, 3) forecasts against the joints, (F, 3) against the hand. MPJPE is
    the mean joint error over all compared frames, FDE the error at the last compared frame.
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


# -- online ----------------------------------------------------------------------------------------


class _FallbackCommit:
    """Commit policy used when `baselines.wrappers.ThresholdCommit` is unavailable: commit to the
    top target once its probability reaches `threshold` and the elapsed fraction of the reach is
    at least `min_fraction`; never re-commit."""

    def __init__(self, predictor: Any, threshold: float, min_fraction: float = 0.0) -> None:
        self.predictor, self.threshold, self.min_fraction = predictor, threshold, min_fraction

    def reset(self, info: dict[str, Any]) -> None:
        from human_models.layouts import get_layout

        start = info.get("start", -1)
        self.predictor.reset(
            get_layout(info["layout"]),
            start=None if start is None or start < 0 else int(start),
            prior=info.get("task_prior"),
        )
        self.duration = float(info.get("reach_duration_s", 1.0)) or 1.0
        self.committed = 0
        self.belief = None

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        from baselines.base import Frame

        fr = info.get("sensor_frames", {})
        joints = fr.get("joints")
        for i in range(len(fr.get("t", ()))):
            self.belief = self.predictor.update(
                Frame(
                    t=float(fr["t"][i]),
                    hand=fr["hand"][i],
                    joints=None if joints is None else joints[i],
                )
            )
        if self.committed or self.belief is None or len(fr.get("t", ())) == 0:
            return 0
        frac = float(fr["t"][-1]) / self.duration
        if self.belief.probs.max() >= self.threshold and frac >= self.min_fraction:
            self.committed = self.belief.top + 1
            return self.committed
        return 0


class _ReplayOrLive:
    """The predictor the online commit policy talks to.

    The bins and assembly scenes are open loop (the person's motion does not depend on the
    robot), so an episode replaying test reach i streams exactly the frames that the offline pass
    streamed: their recorded beliefs are served without calling the predictor again. The moment a
    frame differs (a handover re-targets the hand to the waiting gripper) the live sandboxed
    predictor is reset, fed the frames seen so far, and answers from then on.
    """

    def __init__(self, sb: SandboxedPredictor, traces: list[np.ndarray], test: ReachDataset):
        from baselines.base import frames_of

        self.sb = sb
        self.traces = traces
        self.frames = [frames_of(tr) for tr in test]
        self.replayed = 0
        self.live_updates = 0
        self._i = 0
        self._label: int | None = None

    @property
    def uses_label(self) -> bool:
        return self.sb.uses_label

    def expect(self, i: int, label: int | None) -> None:
        self._i, self._label = int(i), label

    def reset(
        self, layout: Any, *, start: int | None = None, prior: np.ndarray | None = None
    ) -> None:
        self.layout = layout
        self._args = (layout, start, prior)
        self._hist: list[Any] = []
        self._live = False

    def _go_live(self) -> None:
        layout, start, prior = self._args
        self.sb.prefetch(None)
        self.sb.reset(layout, start=start, prior=prior)
        if self.sb.uses_label and self._label is not None:
            self.sb.set_label(self._label)
        for f in self._hist:
            self.sb.update(f)
        self._live = True

    def update(self, frame: Any) -> Any:
        from baselines.base import Belief

        j = len(self._hist)
        ref = self.frames[self._i]
        if (
            not self._live
            and j < len(ref)
            and abs(ref[j].t - float(frame.t)) < 1e-9
            and np.array_equal(ref[j].hand, np.asarray(frame.hand, float), equal_nan=True)
        ):
            self._hist.append(frame)
            self.replayed += 1
            return Belief(self.traces[self._i][j])
        if not self._live:
            self._go_live()
        self._hist.append(frame)
        self.live_updates += 1
        return self.sb.update(frame)


def _policy_cls() -> tuple[Callable[..., Any], str]:
    try:
        from baselines.wrappers import ThresholdCommit

        return ThresholdCommit, "baselines.wrappers.ThresholdCommit"
    except ImportError:
        return _FallbackCommit, "leaderboard.runner._FallbackCommit"


def _online(
    sb: SandboxedPredictor, task: Task, data: TaskData, seed: int, traces: list[np.ndarray]
) -> tuple[list[dict], str]:
    """Per-threshold online episodes (list of per-episode dicts) and the policy used."""
    import gymnasium as gym

    import reach_envs  # noqa: F401 - registers the ids
    from human_models.layouts import get_layout

    on = task.online
    env_id = get_layout(task.layout).env_id
    policy_cls, policy_name = _policy_cls()
    n = len(data.test)
    picks = np.linspace(0, n - 1, min(on.n_episodes, n)).round().astype(int)
    episodes: list[dict] = []
    pred = _ReplayOrLive(sb, traces, data.test)
    env = gym.make(env_id, sensor=task.sensor)
    try:
        for thr in on.thresholds:
            policy = policy_cls(pred, threshold=thr, min_fraction=on.min_fraction)
            for e, i in enumerate(picks):
                obs, info = env.reset(
                    seed=seed * 100_003 + e,
                    options={"trajectory": data.test_truth[i], "observed": data.test[i]},
                )
                info = dict(info)
                info["task_prior"] = None if data.priors is None else data.priors[i]
                pred.expect(i, int(data.test[i].target) if sb.uses_label else None)
                policy.reset(info)
                total, done = 0.0, False
                while not done:
                    action = int(policy(obs, info))
                    obs, r, term, trunc, info = env.step(action)
                    total += float(r)
                    done = bool(term or trunc)
                dt_s = float(info.get("decision_time_s", -1.0))
                dfrac = float(info.get("decision_fraction", -1.0))
                committed = math.isfinite(dt_s) and dt_s >= 0  # the env reports -1: no commit
                episodes.append(
                    {
                        "threshold": thr,
                        "reach": int(i),
                        "seed": seed,
                        "correct": float(bool(info.get("correct", False))),
                        "conflict": float(bool(info.get("conflict", False))),
                        "committed": float(committed),
                        "decision_time_s": dt_s if committed else math.nan,
                        "decision_fraction": dfrac if committed else math.nan,
                        "reward": total,
                        "ti": float(info.get("ti", math.nan)),
                        "pwl": float(info.get("pwl", math.nan)),
                        "min_separation_m": float(info.get("min_separation_m", math.nan)),
                    }
                )
    finally:
        env.close()
    return episodes, policy_name


# -- one (predictor, task) -------------------------------------------------------------------------


def _r(x: Any, nd: int = 5) -> Any:
    if isinstance(x, float):
        return None if not math.isfinite(x) else round(x, nd)
    if isinstance(x, np.ndarray):
        return [_r(float(v), nd) for v in x.ravel()]
    if isinstance(x, list | tuple):
        return [_r(v, nd) for v in x]
    if isinstance(x, dict):
        return {k: _r(v, nd) for k, v in x.items()}
    if isinstance(x, np.floating):
        return _r(float(x), nd)
    if isinstance(x, np.integer):
        return int(x)
    return x


def _ci_block(values: np.ndarray, groups: np.ndarray, scale: float = 1.0) -> dict[str, Any]:
    v = np.asarray(values, dtype=np.float64) * scale
    lo, hi = bootstrap_ci(v, groups)
    mean = float(np.nanmean(v)) if np.isfinite(v).any() else math.nan
    return {"mean": mean, "ci": [lo, hi]}


#: this process's warm sandbox for the built-in predictors (spawned once, reused per task)
_WARM: dict[str, SandboxedPredictor] = {}


def _sandbox_for(entry: Entry, spec: FactorySpec, limits: Limits) -> SandboxedPredictor:
    """A started sandbox for `spec`: submissions always get a fresh child process; built-ins
    (trusted code) share one warm child per process, which saves the interpreter start and the
    imports per task (the dominant cost of the quick suite on a loaded machine)."""
    if entry.kind != "builtin":
        return SandboxedPredictor(spec, limits, allow_label=False).start()
    sb = _WARM.get("builtin")
    if sb is not None and sb.alive:
        return sb.rebuild(spec, limits)
    sb = SandboxedPredictor(spec, limits, allow_label=True).start()
    _WARM["builtin"] = sb
    return sb


def close_warm() -> None:
    """Stop this process's warm sandbox (run_suite does it at the end)."""
    for sb in _WARM.values():
        sb.close()
    _WARM.clear()


def run_task(entry: Entry, task: Task, *, online: bool = True) -> dict[str, Any]:
    """Fit and score `entry` on every seed of `task`; returns the task block of a result
    (``status`` ``ok`` or ``failed`` with the failure record)."""
    t_start = time.monotonic()
    spec = entry.spec_for(task)
    per_reach: dict[str, list] = {
        k: [] for k in ("seed", "primary", "m1", "m2", "nll", "brier", "seen", "target")
    }
    curves_t, curves_d, fronts, episodes, lat = [], [], [], [], []
    info: dict[str, Any] = {}
    fit_s: list[float] = []
    forecast = []
    policy_name = None
    online_note = None
    from baselines.base import frames_of
    from leaderboard.offline import PredictorError, evaluate_offline

    phases = {"prepare": 0.0, "start": 0.0, "fit": 0.0, "offline": 0.0, "online": 0.0}

    def lap(name: str, t0: float) -> float:
        now = time.monotonic()
        phases[name] += now - t0
        return now

    for seed in task.seeds:
        t0 = time.monotonic()
        data = prepare_task(task, seed)
        t0 = lap("prepare", t0)
        left = task.time_budget_s - (time.monotonic() - t_start)
        if left <= 0:
            f = SubmissionFailure(
                "timeout",
                f"{spec.target} used the task's whole time budget of {task.time_budget_s:g} s "
                f"before seed {seed}",
            )
            return _failed(entry, task, seed, f, t_start)
        limits = Limits(left, task.memory_mb)
        sb: SandboxedPredictor | None = None
        try:
            sb = _sandbox_for(entry, spec, limits)
            if entry.kind == "builtin":  # trusted code: one message per reach (see prefetch)
                sb.prefetch([frames_of(tr) for tr in data.test])
            info = dict(sb.info)
            t0 = lap("start", t0)
            sb.fit(data.train)
            fit_s.append(sb.fit_s)
            t0 = lap("fit", t0)
            try:
                off = evaluate_offline(sb, data.test, priors=data.priors, pass_start=True)
            except PredictorError as exc:
                cause = exc.__cause__
                if isinstance(cause, SubmissionFailure):
                    raise cause from None
                detail = str(exc)
                raise SubmissionFailure(
                    "reset" if "reset()" in detail else "update", detail
                ) from None
            traces = [np.asarray(tr) for tr in sb.traces]
            grid = off.grid
            prim = np.array(
                [np.mean(np.interp(PRIMARY_FRACTIONS, grid, c)) for c in off.curve_time]
            )
            per_reach["seed"] += [seed] * off.n_reaches
            per_reach["primary"] += list(100.0 * prim)
            per_reach["m1"] += list(100.0 * off.final_correct)
            per_reach["m2"] += list(100.0 * off.time_correct)
            per_reach["nll"] += list(off.nll)
            per_reach["brier"] += list(off.brier)
            per_reach["seen"] += [bool(s) for s in data.seen]
            per_reach["target"] += [int(t) for t in data.test.targets]
            curves_t.append(off.curve_time)
            curves_d.append(off.curve_distance)
            fronts.append(_front(traces, data.test, task.online.min_fraction))
            lat += sb.update_ms
            fc = _forecast_errors(
                [f[::FORECAST_STRIDE] for f in sb.forecasts], data.test_truth, FORECAST_STRIDE
            )
            if fc is not None:
                forecast.append(fc)
            sb.forecasts.clear()
            t0 = lap("offline", t0)
            if online and task.online.n_episodes > 0 and task.data is None:
                try:
                    eps, policy_name = _online(sb, task, data, seed, traces)
                    episodes += eps
                except SubmissionFailure:
                    raise
                except ImportError as exc:
                    online_note = f"online part skipped: {exc}"
                except Exception as exc:
                    if isinstance(exc.__cause__, SubmissionFailure):
                        raise exc.__cause__ from None
                    online_note = f"online part failed: {exc!r}"
                t0 = lap("online", t0)
        except SubmissionFailure as f:
            return _failed(entry, task, seed, f, t_start, info)
        except Exception as exc:  # a harness problem, recorded rather than hiding other rows
            f = SubmissionFailure("crash", f"harness error: {exc!r}\n{traceback.format_exc()}")
            return _failed(entry, task, seed, f, t_start, info)
        finally:
            if sb is not None and (entry.kind != "builtin" or not sb.alive):
                sb.close()

    seeds = np.array(per_reach["seed"])
    grid = np.asarray(grid)
    ct = np.concatenate(curves_t)
    cd = np.concatenate(curves_d)
    lat_a = np.asarray(lat) if lat else np.zeros(1)
    p95 = float(np.percentile(lat_a, 95))
    seen = np.array(per_reach["seen"])
    prim = np.array(per_reach["primary"])
    # the data's layout: a recorded task (``--data``) without a layout has a fitted one
    data_layout = prepare_task(task, task.seeds[0]).test.layout
    block: dict[str, Any] = {
        "status": "ok",
        "task": task.name,
        "layout": data_layout.name,
        "n_targets": int(data_layout.n_targets),
        "n_reaches": int(seeds.size),
        "seeds": list(task.seeds),
        "predictor_info": info,
        "fit_s": fit_s,
        "wall_s": time.monotonic() - t_start,
        "phases_s": phases,
        "primary": {"name": PRIMARY_SCORE, "doc": PRIMARY_DOC, **_ci_block(prim, seeds)},
        "m1": _ci_block(np.array(per_reach["m1"]), seeds),
        "m2": _ci_block(np.array(per_reach["m2"]), seeds),
        "m4": {
            f"{int(100 * f)}%": _ci_block(
                np.array([np.interp(f, grid, c) for c in ct]), seeds, 100.0
            )
            for f in PRIMARY_FRACTIONS
        },
        "nll": _ci_block(np.array(per_reach["nll"]), seeds),
        "brier": _ci_block(np.array(per_reach["brier"]), seeds),
        "latency_ms": {
            "median": float(np.median(lat_a)),
            "p95": p95,
            "p99": float(np.percentile(lat_a, 99)),
            "max": float(lat_a.max()),
            "n_updates": len(lat),
            "budget_ms": LATENCY_BUDGET_MS,
            "flag": bool(p95 > LATENCY_BUDGET_MS),
        },
        "curve_grid": grid[::5],
        "curve_time": ct.mean(axis=0)[::5] * 100.0,
        "curve_distance": cd.mean(axis=0)[::5] * 100.0,
        "front_offline": _mean_front(fronts),
        "per_reach": {k: per_reach[k] for k in ("seed", "primary", "m1", "seen", "target")},
    }
    if (~seen).any() and seen.any():
        block["primary_seen"] = _ci_block(prim[seen], seeds[seen])
        block["primary_unseen"] = _ci_block(prim[~seen], seeds[~seen])
    if forecast:
        block["forecast"] = {
            k: float(np.mean([f[k] for f in forecast])) for k in ("mpjpe_m", "fde_m")
        }
    if episodes:
        block["online"] = _online_block(episodes, task)
        block["online"]["policy"] = policy_name
    if online_note:
        block["online_note"] = online_note
    return _r(block)


def _mean_front(fronts: list[list[dict]]) -> list[dict]:
    out = []
    for i, thr in enumerate(FRONT_THRESHOLDS):
        rows = [f[i] for f in fronts]
        out.append(
            {
                "threshold": thr,
                **{
                    k: float(np.mean([r[k] for r in rows]))
                    for k in ("accuracy", "decision_fraction", "decision_time_s")
                },
            }
        )
    return out


def _online_block(episodes: list[dict], task: Task) -> dict[str, Any]:
    front = []
    op: dict[str, Any] = {}
    for thr in task.online.thresholds:
        eps = [e for e in episodes if e["threshold"] == thr]
        g = np.array([e["seed"] for e in eps])

        def col(k: str, eps: list[dict] = eps) -> np.ndarray:
            return np.array([e[k] for e in eps], dtype=np.float64)

        row = {
            "threshold": thr,
            "n_episodes": len(eps),
            "correct": _ci_block(col("correct"), g, 100.0),
            "conflict": _ci_block(col("conflict"), g, 100.0),
            "committed": _ci_block(col("committed"), g, 100.0),
            "decision_time_s": _ci_block(col("decision_time_s"), g),
            "decision_fraction": _ci_block(col("decision_fraction"), g),
            "reward": _ci_block(col("reward"), g),
            "ti": _ci_block(col("ti"), g),
        }
        front.append(row)
        if thr == task.online.operating_threshold:
            op = row
    return {"front": front, "operating_point": op}


def _skipped(entry: Entry, task: Task) -> dict[str, Any]:
    return {
        "status": "skipped",
        "task": task.name,
        "layout": task.layout,
        "failure": {
            "cause": "skipped",
            "detail": "not run: an earlier task of this submission failed",
            "fix": "fix the earlier failure",
        },
        "message": "not run: an earlier task of this submission failed",
    }


def _failed(
    entry: Entry,
    task: Task,
    seed: int,
    f: SubmissionFailure,
    t_start: float,
    info: dict[str, Any] | None = None,
) -> dict[str, Any]:
    return {
        "status": "failed",
        "task": task.name,
        "layout": task.layout,
        "seed": seed,
        "failure": f.to_dict(),
        "message": f.message,
        "predictor_info": info or {},
        "wall_s": round(time.monotonic() - t_start, 3),
    }


# -- suites ----------------------------------------------------------------------------------------


def _worker_init() -> None:
    """Process-pool initializer: die with the parent, and stop this worker's warm sandbox when
    the worker exits (a sandbox killed with its worker leaves its semaphores to the resource
    tracker, which then warns of leaked semaphores at the end of the run)."""
    from multiprocessing import util

    from leaderboard.sandbox import die_with_parent

    die_with_parent()
    util.Finalize(None, close_warm, exitpriority=10)


def _unit(args: tuple[dict, dict, bool]) -> dict[str, Any]:
    """Process-pool entry: one (entry, task)."""
    e, t, online = args
    spec = FactorySpec(e["target"], e.get("options", {}), tiny=e.get("tiny", False))
    entry = Entry(e["name"], spec, e["kind"])
    return run_task(entry, task_from_dict(t), online=online)


def run_suite(
    entries: Sequence[Entry],
    suite: Suite,
    *,
    workers: int = 1,
    progress: bool = True,
    online: bool = True,
    command: str = "",
    fail_fast: bool = False,
) -> list[dict[str, Any]]:
    """Score every entry on every task of `suite`; one result dict per entry (see
    `leaderboard.store` for the file format). ``workers > 1`` runs (entry, task) units in a
    spawn-context process pool. With `fail_fast`, an entry's first failed task ends it (its
    remaining tasks are recorded as skipped)."""
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    units = [(e, t) for e in entries for t in suite.tasks]
    blocks: dict[tuple[str, str], dict] = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(units), desc=f"{suite.name} suite", unit="task", file=sys.stderr)
    try:
        if workers == 1:
            dead: set[str] = set()
            for e, t in units:
                if bar is not None:
                    bar.set_postfix_str(f"{e.name} / {t.name}")
                if e.name in dead:
                    blocks[(e.name, t.name)] = _skipped(e, t)
                else:
                    blocks[(e.name, t.name)] = run_task(e, t, online=online)
                    if fail_fast and blocks[(e.name, t.name)]["status"] != "ok":
                        dead.add(e.name)
                if bar is not None:
                    bar.update(1)
        else:
            ctx = mp.get_context("spawn")
            with cf.ProcessPoolExecutor(workers, mp_context=ctx, initializer=_worker_init) as ex:
                futs = {
                    ex.submit(_unit, (e.to_dict(), t.to_dict(), online)): (e, t) for e, t in units
                }
                for fut in cf.as_completed(futs):
                    e, t = futs[fut]
                    try:
                        blocks[(e.name, t.name)] = fut.result()
                        if fail_fast and blocks[(e.name, t.name)]["status"] != "ok":
                            for other, (e2, t2) in futs.items():
                                if e2.name == e.name and other.cancel():
                                    blocks[(e2.name, t2.name)] = _skipped(e2, t2)
                                    if bar is not None:
                                        bar.update(1)
                    except cf.CancelledError:
                        continue
                    except Exception as exc:
                        f = SubmissionFailure("crash", f"worker process failed: {exc!r}")
                        blocks[(e.name, t.name)] = _failed(e, t, -1, f, time.monotonic())
                    if bar is not None:
                        bar.set_postfix_str(f"{e.name} / {t.name}")
                        bar.update(1)
    finally:
        close_warm()
        if bar is not None:
            bar.close()
    return [
        make_result(e, suite, {t.name: blocks[(e.name, t.name)] for t in suite.tasks}, command)
        for e in entries
    ]


def make_result(
    entry: Entry, suite: Suite, tasks: dict[str, dict[str, Any]], command: str = ""
) -> dict[str, Any]:
    """The result record of one entry on one suite."""
    from baselines.io import package_versions

    failures = [
        {"task": name, **b["failure"], "seed": b.get("seed")}
        for name, b in tasks.items()
        if b.get("status") == "failed"
    ]
    ok = [b for b in tasks.values() if b.get("status") == "ok"]
    status = "ok" if len(ok) == len(tasks) else ("failed" if not ok else "partial")
    overall: dict[str, Any] = {"n_tasks": len(ok), "complete": len(ok) == len(tasks)}
    if ok:
        overall.update(overall_score(ok))
    return {
        "schema": RESULT_SCHEMA,
        "schema_version": RESULT_SCHEMA_VERSION,
        "name": entry.name,
        "predictor": entry.to_dict(),
        "suite": {"name": suite.name, "version": suite.version, "hash": suite.content_hash()},
        "status": status,
        "failures": failures,
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds"),
        "command": command,
        "environment": {
            "python": platform.python_version(),
            "platform": platform.platform(),
            "packages": package_versions(),
        },
        "primary_score": PRIMARY_DOC,
        "task_order": list(tasks),
        "tasks": tasks,
        "overall": overall,
    }


def overall_score(blocks: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Mean primary score over tasks with a CI from independent per-task bootstraps."""
    reps = []
    for i, b in enumerate(blocks):
        pr = b["per_reach"]
        reps.append(
            bootstrap_replicates(
                np.array(pr["primary"], dtype=np.float64), np.array(pr["seed"]), seed=i
            )
        )
    score = float(np.mean([b["primary"]["mean"] for b in blocks]))
    lo, hi = np.quantile(np.mean(reps, axis=0), [0.025, 0.975])
    return {"score": round(score, 5), "ci": [round(float(lo), 5), round(float(hi), 5)]}


def pft_surface(suite: Suite, *, pft_options: dict[str, Any] | None = None) -> dict[str, Any]:
    """PFT's performance surface (Pérez-D'Arpino & Shah 2015, Fig. 5a) on the suite's
    ``sort_bins`` data: accuracy over (training reaches per class, fraction of the reach) by
    repeated random sub-sampling (`leaderboard.offline.performance_surface`). The built-in PFT is
    trusted code and runs in this process. Quick: sizes 2–6, 3 libraries; standard: 4–14, 5."""
    import baselines.base as base
    from human_models.synthesis import synthesize
    from leaderboard.offline import performance_surface

    importlib_import("baselines.pft")
    quick = suite.name == "quick"
    sizes = (2, 3, 4, 5, 6) if quick else (4, 6, 8, 10, 12, 14)
    n_lib = 3 if quick else 5
    task = next(t for t in suite.tasks if t.layout == "sort_bins")
    ds = synthesize("sort_bins", max(sizes) + 2, task.subjects, task.sensor, task.seeds[0])
    opts = pft_options or {}
    surf = performance_surface(
        lambda: base.make("pft", **opts), ds, sizes, n_libraries=n_lib, n_test_per_class=2
    )
    return _r(
        {
            "layout": "sort_bins",
            "sensor": task.sensor,
            "train_sizes": list(sizes),
            "n_libraries": n_lib,
            "grid": surf.grid[::5],
            "accuracy": [list(100.0 * row[::5]) for row in surf.accuracy],
        },
        3,
    )


def importlib_import(name: str) -> Any:
    import importlib

    return importlib.import_module(name)
