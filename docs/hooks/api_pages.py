"""The API reference pages: one page per public module of the four packages (mkdocstrings).

A module is public when no part of its dotted name starts with ``_``; the list is read from the
source tree, so a new module gets its page without an edit here.
"""

from __future__ import annotations

import posixpath
import re
from dataclasses import dataclass
from pathlib import Path

#: the packages of the reference, in the order of their dependencies (docs/ARCHITECTURE.md)
PACKAGES: tuple[str, ...] = ("human_models", "reach_envs", "baselines", "leaderboard")


@dataclass(frozen=True)
class ApiPage:
    """One module's reference page: its dotted name and its page path under the docs folder."""

    module: str
    src_uri: str

    @property
    def package(self) -> str:
        """The top-level package of the module."""
        return self.module.partition(".")[0]

    def markdown(self) -> str:
        """The page: the mkdocstrings directive of the module (its members, not its submodules)."""
        return f"::: {self.module}\n"


def _package_modules(folder: Path, dotted: str) -> list[str]:
    """`dotted` and its public modules and subpackages (folders with an ``__init__.py``)."""
    found = [dotted]
    for path in sorted(folder.iterdir()):
        if path.name.startswith(("_", ".")):
            continue
        if path.is_dir() and (path / "__init__.py").is_file():
            found += _package_modules(path, f"{dotted}.{path.name}")
        elif path.suffix == ".py" and path.is_file():
            found.append(f"{dotted}.{path.stem}")
    return found


def public_modules(root: Path, packages: tuple[str, ...] = PACKAGES) -> list[str]:
    """Dotted names of the public modules under `root`, package by package, sorted.

    A folder without an ``__init__.py`` is not a package (not importable as one) and is left
    out with its files.

    Raises:
        FileNotFoundError: a package folder (with its ``__init__.py``) is missing under `root`.
    """
    names: list[str] = []
    for pkg in packages:
        init = root / pkg / "__init__.py"
        if not init.is_file():
            raise FileNotFoundError(f"{init} not found: build the docs from the repository root")
        names.extend(sorted(_package_modules(root / pkg, pkg)))
    return names


def api_pages(root: Path, packages: tuple[str, ...] = PACKAGES) -> list[ApiPage]:
    """The reference pages of every public module, at ``api/<dotted name>.md``."""
    return [ApiPage(m, f"api/{m}.md") for m in public_modules(root, packages)]


def api_index(pages: list[ApiPage]) -> str:
    """The reference's index page: the modules of each package with their links."""
    lines = [
        "# API reference",
        "",
        "Every public module of the four packages, generated from the source by mkdocstrings "
        "(one page per module; a module or name starting with `_` is private and left out).",
        "",
    ]
    for pkg in dict.fromkeys(p.package for p in pages):
        lines += [f"## `{pkg}`", ""]
        lines += [f"- [`{p.module}`]({p.module}.md)" for p in pages if p.package == pkg]
        lines.append("")
    return "\n".join(lines)


_FENCE = re.compile(r"^(```|~~~).*?^\1[ \t]*$", re.S | re.M)
#: a single-backtick code span holding a dotted name, not already the text of a link
_SPAN = re.compile(r"(?<![`\[\w])`(?P<name>[A-Za-z_][\w.]*)`(?![`\]])")


def link_modules(markdown: str, modules: set[str], src_uri: str) -> str:
    """`markdown` with each code span that names a public module (`` `leaderboard.trust.jail` ``)
    linked to that module's reference page, relative to the page at `src_uri`; fenced code
    blocks and double-backtick spans are left as they are."""
    here = posixpath.dirname(src_uri)

    def link(m: re.Match[str]) -> str:
        name = m["name"]
        if name not in modules:
            return m[0]
        return f"[`{name}`]({posixpath.relpath(f'api/{name}.md', here or '.')})"

    out, last = [], 0
    for fence in _FENCE.finditer(markdown):
        out += [_SPAN.sub(link, markdown[last : fence.start()]), fence[0]]
        last = fence.end()
    return "".join([*out, _SPAN.sub(link, markdown[last:])])
