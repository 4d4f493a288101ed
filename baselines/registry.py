"""The predictor registry: one table from a predictor's name to the module that defines it.

Nothing is imported until it is needed: `available()` reads the table, `get(name)` imports the
module of `name` on first use (its `@register` decorator adds the class), so `import baselines`
loads no torch and only `make("hint")` (or another torch predictor) does.

This module imports no other module of the package at run time (the classes it holds import
`baselines.base`, which uses `register`); `Predictor` below is a type annotation only.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any, TypeVar

if TYPE_CHECKING:
    from baselines.base import Predictor

#: name -> module whose import registers the built-in predictor of that name
BUILTINS: dict[str, str] = {
    "constant_velocity": "baselines.reference",
    "fst_trans": "baselines.fst_trans",
    "gmm": "baselines.gmm",
    "hint": "baselines.hint",
    "inverse_planning": "baselines.inverse_planning",
    "ltd_gcn": "baselines.forecast_baselines",
    "medirl": "baselines.medirl",
    "nearest_direction": "baselines.reference",
    "oracle": "baselines.reference",
    "pft": "baselines.pft",
    "popnet": "baselines.popnet",
    "random": "baselines.reference",
    "zero_velocity": "baselines.forecast_baselines",
}

_CLASSES: dict[str, type[Predictor]] = {}

P = TypeVar("P", bound="type[Predictor]")


def register(cls: P) -> P:
    """Class decorator adding a predictor to the registry under `cls.name`."""
    if not cls.name:
        raise ValueError(f"{cls.__name__} needs a non-empty `name` to be registered")
    if cls.name in _CLASSES and _CLASSES[cls.name] is not cls:
        raise ValueError(f"a predictor named {cls.name!r} is already registered")
    _CLASSES[cls.name] = cls
    return cls


def available() -> list[str]:
    """Names of the built-in and the registered predictors, sorted (imports nothing)."""
    return sorted(set(BUILTINS) | set(_CLASSES))


def get(name: str) -> type[Predictor]:
    """The predictor class `name`, importing its module on first use.

    Raises:
        ValueError: `name` is neither built in nor registered (the message lists the names).
    """
    if name not in _CLASSES:
        if name not in BUILTINS:
            raise ValueError(f"unknown predictor {name!r}; available: {available()}")
        importlib.import_module(BUILTINS[name])
    return _CLASSES[name]


def make(name: str, *, preset: str | None = None, **config: Any) -> Predictor:
    """A new, unfitted predictor `name`: its defaults, or preset `preset` (e.g. ``"tiny"``),
    updated with the config options `config`."""
    cls = get(name)
    return cls(**config) if preset is None else cls.from_preset(preset, **config)


def registry() -> dict[str, type[Predictor]]:
    """Name -> class of every predictor, sorted by name (imports every built-in module)."""
    return {name: get(name) for name in available()}


def builtin_modules() -> tuple[str, ...]:
    """The modules of the built-in predictors, each once, in the order of `BUILTINS`."""
    return tuple(dict.fromkeys(BUILTINS.values()))
