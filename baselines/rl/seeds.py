"""Multi-seed RL runs: one run folder per seed under a seeds folder, and their aggregate.

A *seeds folder* holds ``seeds.json`` (the env id, the seeds and the `train` options shared by
every seed) and one run folder per seed, ``seed_<s>/`` (`baselines.rl.runs`). `train_one_seed`
and `evaluate_one_seed` are the picklable jobs an executor runs (``reach-envs train --seeds ...
--backend ray`` runs them as Ray tasks, `leaderboard.cli.rl`); `evaluate_seeds` scores every
seed's policy on the same test episodes, the tuned threshold rule and the oracle once per
distinct predictor, and reports across seeds the inter-quartile mean (IQM) of the per-seed
means with its stratified-bootstrap CI, as Agarwal et al. (2021, "Deep RL at the edge of the
statistical precipice", the rliable library) recommend for few runs: the IQM is the mean of
the middle 50 % of the runs (``scipy.stats.trim_mean(x, 0.25)``), the CI the percentile
interval of the IQM over runs resampled with replacement within each task.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from baselines.rl.runs import METRICS, PREDICTOR_FILE, SUMMARY_FILE, write_record
from human_models.stats import MeanCI

SEEDS_FILE = "seeds.json"
SEEDS_FORMAT = "reach-envs/rl-seeds"
SEEDS_SUMMARY_FORMAT = "reach-envs/rl-seeds-summary"
#: bootstrap replicates of the IQM's CI (rliable's default is 2000 as well)
IQM_BOOT = 2000
#: the policy rows aggregated across seeds (`baselines.rl.evaluate`)
POLICY_ROWS: tuple[str, ...] = ("policy", "policy_sampled")

#: runs a list of ``(function, args)`` jobs, returns their results in the same order
RunJobs = Callable[[Sequence[tuple[Callable[..., Any], tuple[Any, ...]]]], list[Any]]


def seed_folder(folder: str | os.PathLike[str], seed: int) -> Path:
    """The run folder of `seed` in the seeds folder `folder`."""
    return Path(folder) / f"seed_{int(seed)}"


def write_seeds_manifest(
    folder: str | os.PathLike[str], env_id: str, seeds: Sequence[int], options: Mapping[str, Any]
) -> Path:
    """Create `folder` with its ``seeds.json``; `ValueError` for repeated seeds."""
    seeds = [int(s) for s in seeds]
    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"--seeds needs distinct seeds, got {seeds}")
    path = Path(folder) / SEEDS_FILE
    record = {
        "format": SEEDS_FORMAT,
        "env_id": env_id,
        "seeds": seeds,
        "train": dict(options),
        "runs": {str(s): seed_folder(".", s).name for s in seeds},
    }
    Path(folder).mkdir(parents=True, exist_ok=True)
    write_record(path, record)
    return path


def read_seeds_manifest(folder: str | os.PathLike[str]) -> dict[str, Any] | None:
    """The ``seeds.json`` of a seeds folder; None when `folder` is a single run folder.

    Raises:
        ValueError: the manifest is unreadable or names a missing run folder.
    """
    path = Path(folder) / SEEDS_FILE
    if not path.is_file():
        return None
    try:
        rec = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: corrupted ({exc}); re-run `reach-envs train --seeds`") from exc
    if not isinstance(rec, dict) or rec.get("format") != SEEDS_FORMAT:
        raise ValueError(f"{path}: not a reach-envs seeds manifest (format {SEEDS_FORMAT!r})")
    missing = [s for s in rec["seeds"] if not seed_folder(folder, s).is_dir()]
    if missing:
        raise ValueError(
            f"{folder}: no run folder for seeds {missing} (training unfinished?); re-run "
            f"`reach-envs train ... --seeds {' '.join(map(str, rec['seeds']))} --out {folder}`"
        )
    return rec


def train_one_seed(env_id: str, seed: int, folder: str, options: Mapping[str, Any]) -> str:
    """Train the run of `seed` into its run folder (`baselines.rl.train`); its path."""
    from baselines.rl.train import train

    out = seed_folder(folder, seed)
    return str(train(env_id, seed=int(seed), out=out, **{**options, "progress_bar": False}))


def evaluate_one_seed(
    run_dir: str, episodes: int, seed: int, allow_time_limit_change: bool = False
) -> dict[str, Any]:
    """The policy rows of one seed's run (`baselines.rl.evaluate` without the baselines)."""
    from baselines.rl.evaluate import evaluate

    return evaluate(
        run_dir,
        episodes=episodes,
        seed=seed,
        plot=False,
        baselines=False,
        allow_time_limit_change=allow_time_limit_change,
    )


def baselines_of(run_dir: str, episodes: int, seed: int, tune_episodes: int) -> dict[str, Any]:
    """The tuned threshold rule and the oracle on the test episodes of `run_dir`."""
    from baselines.rl.evaluate import MIN_FRACTIONS, THRESHOLDS, baseline_rows
    from baselines.rl.runs import TEST_SEED_BASE, TUNE_SEED_BASE, read_run_config

    cfg = read_run_config(run_dir)
    test = [TEST_SEED_BASE + seed * 100_000 + i for i in range(episodes)]
    tune = [TUNE_SEED_BASE + i for i in range(tune_episodes)]
    return baseline_rows(Path(run_dir), cfg, test, tune, THRESHOLDS, MIN_FRACTIONS, seed)


def iqm(values: ArrayLike) -> float:
    """Inter-quartile mean: the mean of the middle 50 % of the finite `values` (rliable's
    ``aggregate_iqm``: ``scipy.stats.trim_mean(x, 0.25)``)."""
    from scipy.stats import trim_mean

    v = np.asarray(values, dtype=np.float64).ravel()
    v = v[np.isfinite(v)]
    return float(trim_mean(v, 0.25)) if v.size else math.nan


def iqm_ci(
    values: ArrayLike, *, n_boot: int = IQM_BOOT, seed: int = 0, level: float = 0.95
) -> MeanCI:
    """IQM of `values` ((runs,) or (runs, tasks)) and its stratified-bootstrap percentile CI at
    `level`: each replicate resamples the runs with replacement within every task (column)."""
    v = np.asarray(values, dtype=np.float64)
    v = v[:, None] if v.ndim == 1 else v
    if v.ndim != 2 or v.shape[0] == 0:
        raise ValueError(f"values must be (runs,) or (runs, tasks) with runs >= 1, got {v.shape}")
    point = iqm(v)
    if v.shape[0] < 2:
        return MeanCI(point, point, point, v.size)
    rng = np.random.default_rng(seed)
    reps = np.empty(n_boot)
    cols = np.arange(v.shape[1])
    for b in range(n_boot):
        rows = rng.integers(v.shape[0], size=v.shape)
        reps[b] = iqm(v[rows, cols])
    a = (1.0 - level) / 2.0
    lo, hi = np.quantile(reps, [a, 1.0 - a])
    return MeanCI(point, float(lo), float(hi), v.size)


def _predictor_digest(run_dir: str) -> str | None:
    from human_models.fileio import file_sha256

    path = Path(run_dir) / PREDICTOR_FILE
    return file_sha256(path) if path.is_file() else None


def evaluate_seeds(
    folder: str | os.PathLike[str],
    *,
    episodes: int = 500,
    seed: int = 0,
    tune_episodes: int = 100,
    run_jobs: RunJobs | None = None,
    allow_time_limit_change: bool = False,
) -> dict[str, Any]:
    """Score every seed of the seeds folder `folder` on the same `episodes` test episodes, the
    threshold rule (tuned on `tune_episodes`) and the oracle once per distinct predictor, then
    aggregate (`summarize_seeds`); writes ``summary.json`` into `folder` and returns it.
    `run_jobs` runs the per-seed jobs (default: one after another in this process);
    `allow_time_limit_change` as in `baselines.rl.evaluate`."""
    man = read_seeds_manifest(folder)
    if man is None:
        raise ValueError(f"{folder}: no {SEEDS_FILE}; evaluate a single run folder instead")
    runs = [str(seed_folder(folder, s)) for s in man["seeds"]]
    groups: dict[str | None, str] = {}
    for r in runs:
        groups.setdefault(_predictor_digest(r), r)
    jobs: list[tuple[Callable[..., Any], tuple[Any, ...]]] = [
        (evaluate_one_seed, (r, episodes, seed, allow_time_limit_change)) for r in runs
    ]
    jobs += [(baselines_of, (r, episodes, seed, tune_episodes)) for r in groups.values()]
    results = (run_jobs or _serial)(jobs)
    per_seed, base = results[: len(runs)], dict(zip(groups, results[len(runs) :], strict=True))
    rows = [base[_predictor_digest(r)] for r in runs]
    out = summarize_seeds(man, per_seed, rows, seed=seed)
    out.update(run_dir=str(folder), episodes=episodes, tune_episodes=tune_episodes)
    changes = {
        str(s): r["spec_change"]
        for s, r in zip(man["seeds"], per_seed, strict=True)
        if "spec_change" in r
    }
    if changes:
        out["spec_change"] = changes
    write_record(Path(folder) / SUMMARY_FILE, out)
    return out


def _serial(jobs: Sequence[tuple[Callable[..., Any], tuple[Any, ...]]]) -> list[Any]:
    return [fn(*args) for fn, args in jobs]


def summarize_seeds(
    manifest: Mapping[str, Any],
    per_seed: Sequence[Mapping[str, Any]],
    baselines: Sequence[Mapping[str, Any]],
    *,
    seed: int = 0,
) -> dict[str, Any]:
    """Across seeds: the IQM [95 % stratified-bootstrap CI] of every metric's per-seed mean for
    each policy row, the threshold rule and the oracle (per seed: the rows of its predictor;
    one predictor for all seeds gives one rule), and the per-seed means."""
    out: dict[str, Any] = {
        "format": SEEDS_SUMMARY_FORMAT,
        "env_id": manifest["env_id"],
        "seeds": list(manifest["seeds"]),
        "aggregate": "IQM of per-seed means, 95 % stratified-bootstrap CI over seeds",
        "per_seed": {},
    }
    for row in POLICY_ROWS:
        means = {m: [float(s[row][m]["mean"]) for s in per_seed] for m in METRICS}
        out[row] = {m: _ci_dict(iqm_ci(v, seed=seed)) for m, v in means.items()}
        out["per_seed"][row] = means["reward"]
    for row in ("threshold_rule", "oracle"):
        have = [b[row] for b in baselines if row in b]
        if not have:
            continue
        means = {m: [float(h[m]["mean"]) for h in have] for m in METRICS}
        out[row] = {m: _ci_dict(iqm_ci(v, seed=seed)) for m, v in means.items()}
        if row == "threshold_rule" and len({json.dumps(h["reward"]) for h in have}) == 1:
            out[row] = {m: dict(have[0][m]) for m in METRICS}  # one predictor: its own CI
            out[row].update(threshold=have[0]["threshold"], min_fraction=have[0]["min_fraction"])
        out["per_seed"][row] = means["reward"]
    if "threshold_rule" in out:
        r = out["threshold_rule"]["reward"]
        for row in POLICY_ROWS:
            p = out[row]["reward"]
            out[f"{row}_beats_rule"] = bool(p["lo"] > r["hi"])
            out[f"rule_beats_{row}"] = bool(r["lo"] > p["hi"])
    return out


def _ci_dict(ci: MeanCI) -> dict[str, float]:
    return {"mean": ci.mean, "lo": ci.lo, "hi": ci.hi, "n": ci.n}


def format_seeds_summary(s: Mapping[str, Any]) -> str:
    """A plain-text table of an `evaluate_seeds` summary."""
    from baselines.rl.evaluate import metric_lines

    names = [n for n in (*POLICY_ROWS, "threshold_rule", "oracle") if n in s]
    lines = [
        f"{s['env_id']}  seeds {s['seeds']}  {s.get('episodes', '?')} test episodes each  "
        f"({s['aggregate']})"
    ]
    lines += metric_lines(s, names)
    for n, vals in s["per_seed"].items():
        lines.append(f"per-seed reward, {n}: " + ", ".join(f"{v:.3f}" for v in vals))
    if "threshold_rule" in s and "threshold" in s["threshold_rule"]:
        tr = s["threshold_rule"]
        lines.append(
            f"threshold rule: threshold {tr['threshold']}, min_fraction {tr['min_fraction']}"
        )
    return "\n".join(lines)
