"""The leaderboard: frozen suites, offline and online scoring of any predictor, a results store
that loses nothing, and the rendered board. Also home of the `reach-envs` command.

Names are imported lazily, so `reach-envs synth` does not pay for torch or PyBullet.
"""

from __future__ import annotations

from typing import Any

_EXPORTS = {
    "evaluate_offline": "leaderboard.offline",
    "performance_surface": "leaderboard.surface",
    "OfflineResult": "leaderboard.offline",
    "PerformanceSurface": "leaderboard.surface",
    "PredictorError": "leaderboard.offline",
    "Entry": "leaderboard.entries",
    "builtin_entries": "leaderboard.entries",
    "prepare_task": "leaderboard.data",
    "TaskData": "leaderboard.data",
    "run_suite": "leaderboard.runner",
    "run_task": "leaderboard.runner",
    "close_warm": "leaderboard.predictor_cell",
    "pft_surface": "leaderboard.surface",
    "bootstrap_ci": "human_models.stats",
    "TaskResult": "leaderboard.task_results",
    "FailedTask": "leaderboard.task_results",
    "SkippedTask": "leaderboard.task_results",
    "OnlineResult": "leaderboard.commit_score",
    "commit_score": "leaderboard.commit_score",
    "tune_rule": "leaderboard.tuning",
    "paired_episodes": "leaderboard.online",
    "RECORDED": "leaderboard.suites",
    "Seal": "leaderboard.seal",
    "SuiteResult": "leaderboard.results",
    "FactorySpec": "leaderboard.sandbox",
    "Limits": "leaderboard.sandbox",
    "SandboxedPredictor": "leaderboard.sandbox",
    "SubmissionFailure": "leaderboard.failures",
    "FAILURE_CAUSES": "leaderboard.failures",
    "validate_factory": "leaderboard.sandbox",
    "default_home": "leaderboard.store",
    "save_result": "leaderboard.store",
    "load_results": "leaderboard.store",
    "render": "leaderboard.board",
    "render_markdown": "leaderboard.board",
    "render_html": "leaderboard.board",
    "QUICK": "leaderboard.suites",
    "STANDARD": "leaderboard.suites",
    "SUITES": "leaderboard.suites",
    "Suite": "leaderboard.suites",
    "Task": "leaderboard.suites",
    "get_suite": "leaderboard.suites",
    "submit": "leaderboard.cli.board",
    "__version__": "human_models",  # one version for the four packages
}

__all__ = sorted(set(_EXPORTS) - {"__version__"})
__version__: str  # from human_models, on first use


def __getattr__(name: str) -> Any:
    # imported here, so that `import leaderboard` (the CLI's parsers) loads no human_models
    from human_models.names import lazy_exports

    return lazy_exports(__name__, _EXPORTS)(name)
