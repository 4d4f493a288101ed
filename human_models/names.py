"""Resolving names: a preset table looked up with one error message (sensors, layouts,
suites), and a package's names imported on first use."""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

T = TypeVar("T")


def lookup(table: Mapping[str, T], name: object, kind: type[T], what: str) -> T:
    """The entry of `table` called `name`; an instance of `kind` is returned as is (anything
    else that is not a name of `table`, e.g. a bool, is an unknown name).

    Raises:
        ValueError: an unknown name; the message names `what` (e.g. ``"sensor"``) and lists the
            known names.
    """
    if isinstance(name, kind):
        return name
    try:
        return table[name]  # type: ignore[index]
    except (KeyError, TypeError):
        raise ValueError(f"unknown {what} {name!r}; expected one of {tuple(table)}") from None


def lazy_exports(package: str, exports: Mapping[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` for `package` that imports ``exports[name]`` (a module path) on
    first use and returns its attribute `name` (cached in the package's namespace)."""
    import sys

    def __getattr__(name: str) -> Any:
        try:
            module = exports[name]
        except KeyError:
            raise AttributeError(f"module {package!r} has no attribute {name!r}") from None
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)
        return value

    return __getattr__
