"""The leaderboard: frozen suites, offline and online scoring of any predictor, a results store
that loses nothing, and the rendered board. Also home of the `reach-envs` command.

Names are imported lazily, so `reach-envs synth` does not pay for torch or PyBullet.
"""

from __future__ import annotations

from typing import Any

_EXPORTS = {
    "evaluate_offline": "leaderboard.protocol.offline",
    "performance_surface": "leaderboard.protocol.surface",
    "OfflineResult": "leaderboard.protocol.offline",
    "PerformanceSurface": "leaderboard.protocol.surface",
    "PredictorError": "leaderboard.protocol.offline",
    "Entry": "leaderboard.execution.entries",
    "builtin_entries": "leaderboard.execution.entries",
    "prepare_task": "leaderboard.protocol.data",
    "TaskData": "leaderboard.protocol.data",
    "run_suite": "leaderboard.execution.runner",
    "run_task": "leaderboard.execution.runner",
    "close_warm": "leaderboard.execution.predictor_cell",
    "pft_surface": "leaderboard.protocol.surface",
    "bootstrap_ci": "human_models.stats",
    "TaskResult": "leaderboard.protocol.task_results",
    "FailedTask": "leaderboard.protocol.task_results",
    "SkippedTask": "leaderboard.protocol.task_results",
    "OnlineResult": "leaderboard.protocol.commit_score",
    "commit_score": "leaderboard.protocol.commit_score",
    "tune_rule": "leaderboard.protocol.tuning",
    "paired_episodes": "leaderboard.protocol.online",
    "RECORDED": "leaderboard.protocol.suites",
    "Seal": "leaderboard.trust.seal",
    "SuiteResult": "leaderboard.protocol.results",
    "FactorySpec": "leaderboard.trust.sandbox",
    "Limits": "leaderboard.trust.sandbox",
    "SandboxedPredictor": "leaderboard.trust.sandbox",
    "SubmissionFailure": "leaderboard.trust.failures",
    "FAILURE_CAUSES": "leaderboard.trust.failures",
    "validate_factory": "leaderboard.trust.sandbox",
    "default_home": "leaderboard.protocol.store",
    "save_result": "leaderboard.protocol.store",
    "load_results": "leaderboard.protocol.store",
    "render": "leaderboard.publish.board",
    "render_markdown": "leaderboard.publish.board",
    "render_html": "leaderboard.publish.board",
    "QUICK": "leaderboard.protocol.suites",
    "STANDARD": "leaderboard.protocol.suites",
    "SUITES": "leaderboard.protocol.suites",
    "Suite": "leaderboard.protocol.suites",
    "Task": "leaderboard.protocol.suites",
    "get_suite": "leaderboard.protocol.suites",
    "submit": "leaderboard.cli.board",
    "__version__": "human_models",  # one version for the four packages
}

__all__ = sorted(set(_EXPORTS) - {"__version__"})
__version__: str  # from human_models, on first use


def __getattr__(name: str) -> Any:
    # imported here, so that `import leaderboard` (the CLI's parsers) loads no human_models
    from human_models.names import lazy_exports

    return lazy_exports(__name__, _EXPORTS)(name)
