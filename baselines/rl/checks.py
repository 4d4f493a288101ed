"""Checks of `baselines.rl.train`'s arguments that run before anything is written."""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from typing import Any

from baselines.rl.algos import algo_class

#: Arguments of an SB3 algorithm's constructor that `train` sets itself (not hyperparameters).
_SET_BY_TRAIN = ("self", "policy", "env", "seed", "verbose", "tensorboard_log", "device")


def check_hyperparams(algo: str, hyperparams: Mapping[str, Any] | None) -> None:
    """`ValueError` for a hyperparameter `algo`'s SB3 class does not take, or a value of
    another kind than its default's (a number for a number, true/false for a flag)."""
    params = inspect.signature(algo_class(algo).__init__).parameters
    allowed = sorted(k for k in params if not k.startswith("_") and k not in _SET_BY_TRAIN)
    for name, value in dict(hyperparams or {}).items():
        if name not in allowed:
            raise ValueError(
                f"unknown hyperparameter {name!r} of {algo_class(algo).__name__} (--hp "
                f"{name}=...); it takes: {', '.join(allowed)}"
            )
        default = params[name].default
        if isinstance(default, bool) and not isinstance(value, bool):
            raise ValueError(f"hyperparameter {name}={value!r}: expected true or false")
        number = isinstance(value, int | float) and not isinstance(value, bool)
        if isinstance(default, int | float) and not isinstance(default, bool) and not number:
            raise ValueError(
                f"hyperparameter {name}={value!r}: expected a number like {default!r} "
                f"(--hp {name}={default!r})"
            )
