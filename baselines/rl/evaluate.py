"""Scoring a run folder: the policy (argmax and sampled actions) against the best threshold rule
for the same predictor and the oracle, on the same test episodes, with bootstrap CIs."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any, cast

import gymnasium as gym
import numpy as np

from baselines.rl.plots import plot_summary
from baselines.rl.runs import (
    METRICS,
    PLOT_FILE,
    SUMMARY_FILE,
    SUMMARY_ROWS,
    TEST_SEED_BASE,
    TIME_LIMIT_KEYS,
    TUNE_SEED_BASE,
    RunFolderError,
    load_model,
    read_run_config,
    rebuild_env,
    spec_change,
    write_record,
)
from human_models.stats import bootstrap_ci

if TYPE_CHECKING:
    from reach_envs.env import ReachEnv

#: Threshold-rule grid swept on training episodes (top-probability threshold, earliest fraction).
THRESHOLDS: tuple[float, ...] = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
#: min_fraction is `ThresholdCommit`'s elapsed fraction: time since the reach start over the
#: env's time limit (reach + ``max_hold_s``), so a 1 s reach ends near 0.25.
MIN_FRACTIONS: tuple[float, ...] = (0.0, 0.1, 0.2, 0.25, 0.3, 0.4)

EpisodePolicy = Callable[[Any, dict[str, Any]], int]
"""A commit policy: (observation, info) -> action."""


def run_episodes(
    env: gym.Env,
    policy: EpisodePolicy,
    seeds: Sequence[int],
    reset_policy: Callable[[dict[str, Any]], None] | None = None,
    bar: Any | None = None,
) -> dict[str, np.ndarray]:
    """Roll out `policy(obs, info) -> action` for one episode per env seed; per-episode arrays of
    return, correctness, decision time (s; NaN without a commit), decision fraction, conflict,
    tolerance-index proxy and whether any commit was made (the keys of `METRICS`). `bar` (a
    tqdm bar) advances by one per episode."""
    rows: dict[str, list[float]] = {k: [] for k in METRICS}
    for s in seeds:
        obs, info = env.reset(seed=int(s))
        if reset_policy is not None:
            reset_policy(info)
        ret, done = 0.0, False
        while not done:
            obs, r, term, trunc, info = env.step(policy(obs, info))
            ret += float(r)
            done = term or trunc
        dt = float(info["decision_time_s"])  # reach-envs: -1.0 = no commit (older: NaN)
        if "commitment" in info:
            committed = int(info["commitment"]) >= 0
        else:
            committed = bool(np.isfinite(dt) and dt >= 0)
        rows["reward"].append(ret)
        rows["accuracy"].append(float(bool(info["correct"])))
        rows["decision_time_s"].append(dt if committed else math.nan)
        rows["decision_fraction"].append(
            float(info["decision_fraction"]) if committed else math.nan
        )
        rows["conflict_rate"].append(float(bool(info["conflict"])))
        rows["ti"].append(float(info["ti"]))
        rows["commit_rate"].append(float(committed))
        if bar is not None:
            bar.update(1)
    return {k: np.asarray(v) for k, v in rows.items()}


def summarize(rows: Mapping[str, np.ndarray], seed: int = 0) -> dict[str, dict[str, float]]:
    """Mean and 95 % bootstrap CI (`human_models.stats.bootstrap_ci`) of every metric in
    `rows`, as ``{"mean", "lo", "hi", "n"}`` records."""
    return {k: asdict(bootstrap_ci(v, seed=seed)) for k, v in rows.items()}


def tune_threshold_rule(
    env: gym.Env,
    predictor_path: str | os.PathLike[str],
    seeds: Sequence[int],
    thresholds: Sequence[float] = THRESHOLDS,
    min_fractions: Sequence[float] = MIN_FRACTIONS,
    bar: Any | None = None,
) -> tuple[dict[str, float], list[dict[str, float]]]:
    """The `ThresholdCommit` rule (threshold, min_fraction) with the highest mean return over the
    training-seed episodes `seeds`; returns (best, every grid point's mean return). `bar`
    advances by one per episode."""
    grid = []
    for th in thresholds:
        for mf in min_fractions:
            rows = threshold_rows(env, predictor_path, seeds, th, mf, bar)
            grid.append(
                {"threshold": th, "min_fraction": mf, "reward": float(rows["reward"].mean())}
            )
    best = max(grid, key=lambda g: g["reward"])
    return best, grid


def threshold_rows(
    env: gym.Env,
    predictor_path: str | os.PathLike[str],
    seeds: Sequence[int],
    threshold: float,
    min_fraction: float,
    bar: Any | None = None,
) -> dict[str, np.ndarray]:
    """`run_episodes` of the `ThresholdCommit` rule on the predictor saved at `predictor_path`."""
    from baselines.io import load_predictor
    from baselines.wrappers import ThresholdCommit

    rule = ThresholdCommit(
        load_predictor(Path(predictor_path)), threshold=threshold, min_fraction=min_fraction
    )
    return run_episodes(env, rule, seeds, reset_policy=rule.reset, bar=bar)


def evaluate(
    run_dir: str | os.PathLike[str],
    episodes: int = 500,
    seed: int = 0,
    *,
    tune_episodes: int = 100,
    thresholds: Sequence[float] = THRESHOLDS,
    min_fractions: Sequence[float] = MIN_FRACTIONS,
    plot: bool = True,
    baselines: bool = True,
    allow_time_limit_change: bool = False,
    progress: bool = False,
) -> dict[str, Any]:
    """Score the run's policy on `episodes` test episodes next to the best threshold rule for the
    same predictor (tuned on `tune_episodes` training-seed episodes) and the oracle; writes
    ``summary.json`` (and ``summary.png``) into the run folder and returns the summary.

    The policy is scored twice on the same episodes (rows of `SUMMARY_ROWS`): ``policy`` takes
    its most probable action (SB3's ``deterministic=True``), ``policy_sampled`` samples its
    actions (seeded by `seed`) as during training. ``<row>_beats_rule`` /
    ``rule_beats_<row>`` say whether the reward CIs are apart.

    Every metric comes with a 95 % bootstrap CI: ``reward`` (mean return), ``accuracy``,
    ``decision_time_s`` and ``decision_fraction`` (episodes with a commitment), ``conflict_rate``,
    ``ti`` (tolerance-index proxy, MEDIRL Eq. 12) and ``commit_rate``. ``baselines=False``
    scores the policy rows only (no threshold rule, no oracle; what `baselines.rl.seeds` does
    per seed, scoring those once for all seeds). ``allow_time_limit_change`` scores a run
    whose env spec differs from the recorded one only in the registered TimeLimit
    (`TIME_LIMIT_KEYS`; other differences still raise), recording the difference as
    ``spec_change``. ``progress`` shows a bar per phase on stderr (`phase_bar`: each phase's
    episodes cost alike, so each bar's ETA holds).
    """
    import torch

    run_dir = Path(run_dir)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    cfg = read_run_config(run_dir)
    change = _time_limit_change(run_dir) if allow_time_limit_change else {}
    model = load_model(run_dir, cfg, check=not change)
    torch.set_num_threads(1)
    env = rebuild_env(run_dir, check=not change)
    test_seeds = [TEST_SEED_BASE + seed * 100_000 + i for i in range(episodes)]
    tune_seeds = [TUNE_SEED_BASE + i for i in range(tune_episodes)]
    t0 = time.perf_counter()
    policy_rows, sampled_rows = _policy_rows(model, env, test_seeds, seed, progress)
    out: dict[str, Any] = {
        "run_dir": str(run_dir),
        "env_id": cfg["env_id"],
        "algo": cfg["algo"],
        "predictor": cfg["predictor"]["name"],
        "episodes": episodes,
        "test_seeds": f"{test_seeds[0]}..{test_seeds[-1]}",
        "policy": summarize(policy_rows, seed),
        "policy_sampled": summarize(sampled_rows, seed),
    }
    if change:
        out["spec_change"] = change
    if baselines:
        out.update(
            baseline_rows(
                run_dir, cfg, test_seeds, tune_seeds, thresholds, min_fractions, seed, progress
            )
        )
    out["eval_wall_s"] = time.perf_counter() - t0
    if "threshold_rule" in out:
        r = out["threshold_rule"]["reward"]
        for name in ("policy", "policy_sampled"):
            p = out[name]["reward"]
            out[f"{name}_beats_rule"] = bool(p["lo"] > r["hi"])
            out[f"rule_beats_{name}"] = bool(r["lo"] > p["hi"])
    write_record(run_dir / SUMMARY_FILE, out)
    if plot:
        out["plot"] = str(plot_summary(out, run_dir / PLOT_FILE))
    return out


def _time_limit_change(run_dir: Path) -> dict[str, list[Any]]:
    """The run's spec change (`spec_change`), or `RunFolderError` when it goes beyond the
    TimeLimit."""
    change = spec_change(run_dir)
    other = sorted(set(change) - set(TIME_LIMIT_KEYS))
    if other:
        raise RunFolderError(
            f"{run_dir}: the env spec changed in {other} since training ({change}), not only in "
            f"its time limit {list(TIME_LIMIT_KEYS)}; retrain the run"
        )
    return change


def phase_bar(desc: str, total: int, enabled: bool) -> Any:
    """A tqdm bar on stderr of one evaluation phase (`total` episodes; off unless `enabled`)."""
    import sys

    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="episode", file=sys.stderr, disable=not enabled)


def _policy_rows(
    model: Any, env: gym.Env, test_seeds: Sequence[int], seed: int, progress: bool = False
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """`run_episodes` of the SB3 `model` in `env` (closed at the end) on `test_seeds`: by its
    most probable actions, then sampling its actions (torch seeded by `seed`)."""
    import torch

    def act(obs: Any, info: dict[str, Any]) -> int:
        a, _ = model.predict(obs, deterministic=True)
        return int(a)

    def sample(obs: Any, info: dict[str, Any]) -> int:
        a, _ = model.predict(obs, deterministic=False)
        return int(a)

    n = len(test_seeds)
    try:
        with phase_bar("policy (argmax)", n, progress) as bar:
            policy_rows = run_episodes(env, act, test_seeds, bar=bar)
        torch.manual_seed(seed)  # the sampled actions are reproducible
        with phase_bar("policy (sampled)", n, progress) as bar:
            sampled_rows = run_episodes(env, sample, test_seeds, bar=bar)
    finally:
        env.close()
    return policy_rows, sampled_rows


def baseline_rows(
    run_dir: Path,
    cfg: Mapping[str, Any],
    test_seeds: Sequence[int],
    tune_seeds: Sequence[int],
    thresholds: Sequence[float],
    min_fractions: Sequence[float],
    seed: int,
    progress: bool = False,
) -> dict[str, Any]:
    """The summary rows ``threshold_rule`` (with a predictor: tuned on `tune_seeds`) and
    ``oracle`` on `test_seeds`, for the run folder `run_dir` with config `cfg` (``progress``:
    a bar per phase)."""
    base = gym.make(cfg["env_id"], **cfg["env_kwargs"])
    ckpt = cfg["predictor"]["checkpoint"]
    # the threshold rule reads obs["elapsed"] (min_fraction): the same env with Dict observations
    rule_env = (
        gym.make(cfg["env_id"], **{**cfg["env_kwargs"], "flatten": False})
        if ckpt is not None
        else None
    )
    out: dict[str, Any] = {}
    try:
        if rule_env is not None:
            n_grid = len(thresholds) * len(min_fractions) * len(tune_seeds)
            with phase_bar("tuning the threshold rule", n_grid, progress) as bar:
                best, grid = tune_threshold_rule(
                    rule_env, run_dir / ckpt, tune_seeds, thresholds, min_fractions, bar
                )
            with phase_bar("threshold rule", len(test_seeds), progress) as bar:
                th, mf = best["threshold"], best["min_fraction"]
                rule_rows = threshold_rows(rule_env, run_dir / ckpt, test_seeds, th, mf, bar)
            out["threshold_rule"] = {
                **summarize(rule_rows, seed),
                "threshold": best["threshold"],
                "min_fraction": best["min_fraction"],
                "tuned_on": f"env seeds {tune_seeds[0]}..{tune_seeds[-1]} (training seeds)",
                "grid": grid,
            }
        oracle = cast("ReachEnv", base.unwrapped)
        with phase_bar("oracle", len(test_seeds), progress) as bar:
            rows = run_episodes(base, lambda o, i: oracle.oracle_action(), test_seeds, bar=bar)
        out["oracle"] = summarize(rows, seed)
    finally:
        base.close()
        if rule_env is not None:
            rule_env.close()
    return out


def metric_lines(s: Mapping[str, Any], names: list[str]) -> list[str]:
    """The header and one line per metric of a summary `s`: each row of `names`'s mean
    [95 % CI] (`evaluate` and `baselines.rl.seeds` summaries alike)."""
    lines = [f"{'metric':18s}" + "".join(f"{n:>28s}" for n in names)]
    for m in METRICS:
        cells = "".join(
            f"{s[n][m]['mean']:>10.3f} [{s[n][m]['lo']:.3f}, {s[n][m]['hi']:.3f}]".rjust(28)
            for n in names
        )
        lines.append(f"{m:18s}{cells}")
    return lines


def format_summary(s: Mapping[str, Any]) -> str:
    """A plain-text table of an `evaluate` summary: every metric's mean [95 % CI] per row."""
    names = [n for n in SUMMARY_ROWS if n in s]
    lines = [f"{s['env_id']}  {s['episodes']} test episodes  (mean [95 % CI])"]
    lines += metric_lines(s, names)
    if "threshold_rule" in s:
        tr = s["threshold_rule"]
        lines.append(
            f"threshold rule: threshold {tr['threshold']}, min_fraction {tr['min_fraction']}"
        )
    return "\n".join(lines)
