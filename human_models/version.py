"""The project's version: one number for the four packages and the two commands.

It is the installed ``reach-envs`` distribution's (its metadata, `importlib.metadata`); a source
tree that is not installed reads the ``version`` of its ``pyproject.toml``. The packages expose it
as ``__version__`` on first use (their module ``__getattr__``), so importing them reads nothing.
"""

from __future__ import annotations

import sys
from importlib import metadata
from pathlib import Path

DISTRIBUTION = "reach-envs"
"""The distribution name (``[project] name`` in pyproject.toml)."""

UNKNOWN = "0+unknown"
"""The version of a tree that is neither installed nor has a readable pyproject.toml."""


def source_tree_version(root: Path | None = None) -> str | None:
    """``[project] version`` of the ``pyproject.toml`` in `root` (default: the folder holding
    the packages), or None when there is none, it cannot be parsed or it is another project's."""
    if sys.version_info < (3, 11):  # Python 3.10: no TOML parser in the standard library
        return None
    else:  # the version check in an if/else, so mypy skips this branch when checking for 3.10
        import tomllib

        path = (
            root if root is not None else Path(__file__).resolve().parents[1]
        ) / "pyproject.toml"
        try:
            project = tomllib.loads(path.read_text(encoding="utf-8")).get("project", {})
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
            return None
        if project.get("name") != DISTRIBUTION or not isinstance(project.get("version"), str):
            return None
        return project["version"]


def distribution_version() -> str:
    """The installed distribution's version, else the source tree's, else `UNKNOWN`."""
    try:
        return metadata.version(DISTRIBUTION)
    except metadata.PackageNotFoundError:
        return source_tree_version() or UNKNOWN


__version__: str = distribution_version()
