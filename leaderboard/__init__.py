"""The leaderboard: frozen suites, offline and online scoring of any predictor, a results store
that loses nothing, and the rendered board. Also home of the `reach-envs` command.

Names are imported lazily, so `reach-envs synth` does not pay for torch or PyBullet.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "evaluate_offline": "leaderboard.offline",
    "performance_surface": "leaderboard.offline",
    "OfflineResult": "leaderboard.offline",
    "PerformanceSurface": "leaderboard.offline",
    "PredictorError": "leaderboard.offline",
    "Entry": "leaderboard.runner",
    "builtin_entries": "leaderboard.runner",
    "run_suite": "leaderboard.runner",
    "run_task": "leaderboard.runner",
    "bootstrap_ci": "leaderboard.runner",
    "FactorySpec": "leaderboard.sandbox",
    "Limits": "leaderboard.sandbox",
    "SandboxedPredictor": "leaderboard.sandbox",
    "SubmissionFailure": "leaderboard.sandbox",
    "validate_factory": "leaderboard.sandbox",
    "save_result": "leaderboard.store",
    "load_results": "leaderboard.store",
    "render": "leaderboard.render",
    "QUICK": "leaderboard.suites",
    "STANDARD": "leaderboard.suites",
    "SUITES": "leaderboard.suites",
    "Suite": "leaderboard.suites",
    "Task": "leaderboard.suites",
    "get_suite": "leaderboard.suites",
    "submit": "leaderboard.board_cli",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    try:
        module = _EXPORTS[name]
    except KeyError:
        raise AttributeError(f"module 'leaderboard' has no attribute {name!r}") from None
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
