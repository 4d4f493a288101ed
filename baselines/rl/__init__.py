"""Train and evaluate stable-baselines3 robot policies on the reach-envs scenes.

`train` fits a predictor, builds the env stack (`stack`), trains an SB3 policy and writes a run
folder (`runs`); `evaluate` rebuilds that stack and scores the policy against the best
threshold rule for the same predictor and the oracle; `plots` draws the summary; `seeds`
holds one run per seed and scores them together (the IQM across seeds); `marl` trains the
human and the robot together on the PettingZoo parallel env. The ``reach-envs train`` and
``reach-envs evaluate`` commands (`leaderboard.cli.rl`) call `train` and `evaluate` (with
``--seeds``: `seeds`, each seed a job of a local pool or Ray, `leaderboard.execution.executors`).

Example::

    from baselines.rl import train, evaluate
    run = train("ReachEnvs/Handover-v0", algo="ppo", predictor="pft", steps=200_000,
                out="runs/h1", n_envs=2, seed=0)
    summary = evaluate(run, episodes=500)
    print(summary["policy"]["reward"], summary["threshold_rule"]["reward"])
"""

from baselines.rl.algos import (
    ALGOS,
    DEFAULT_HYPERPARAMS,
    TOP_HYPERPARAMS,
    algo_class,
    algos_for,
    check_algo_fits,
)
from baselines.rl.evaluate import (
    MIN_FRACTIONS,
    THRESHOLDS,
    evaluate,
    format_summary,
    run_episodes,
    summarize,
    tune_threshold_rule,
)
from baselines.rl.plots import plot_summary
from baselines.rl.runs import (
    METRICS,
    SUMMARY_ROWS,
    RunFolderError,
    load_model,
    read_run_config,
    rebuild_env,
    spec_record,
)
from baselines.rl.seeds import (
    SEEDS_FILE,
    evaluate_seeds,
    format_seeds_summary,
    iqm,
    iqm_ci,
    read_seeds_manifest,
    seed_folder,
)
from baselines.rl.stack import ACTION_MODES, ACTIONS_AUTO, PREDICTOR_NONE, make_env_stack
from baselines.rl.train import fit_predictor, train

__all__ = [
    "ACTIONS_AUTO",
    "ACTION_MODES",
    "ALGOS",
    "DEFAULT_HYPERPARAMS",
    "METRICS",
    "MIN_FRACTIONS",
    "PREDICTOR_NONE",
    "SEEDS_FILE",
    "SUMMARY_ROWS",
    "THRESHOLDS",
    "TOP_HYPERPARAMS",
    "RunFolderError",
    "algo_class",
    "algos_for",
    "check_algo_fits",
    "evaluate",
    "evaluate_seeds",
    "fit_predictor",
    "format_seeds_summary",
    "format_summary",
    "iqm",
    "iqm_ci",
    "load_model",
    "make_env_stack",
    "plot_summary",
    "read_run_config",
    "read_seeds_manifest",
    "rebuild_env",
    "run_episodes",
    "seed_folder",
    "spec_record",
    "summarize",
    "train",
    "tune_threshold_rule",
]
