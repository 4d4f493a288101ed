"""Looking a name up in a table of presets (sensors, layouts, suites...), with one error message."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypeVar

T = TypeVar("T")


def lookup(table: Mapping[str, T], name: str | T, kind: type[T], what: str) -> T:
    """The entry of `table` called `name`; an instance of `kind` is returned as is.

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
