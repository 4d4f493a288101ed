"""The MkDocs hook of the site: generated pages and the navigation that lists them.

Registered in ``mkdocs.yml`` (``hooks:``). At every build it writes, in memory,

- ``envs/``: one page per scene of `human_models.layouts.SCENES` (`env_pages`),
- ``predictors/``: one page per name of `baselines.available()` (`predictor_pages`),
- ``api/``: one reference page per public module of the four packages (`api_pages`),
- ``changelog.md``: the repository's ``CHANGELOG.md``,
- ``assets/mathjax/``: the maths renderer, copied from its installed package (`maths`),

and expands the navigation: a nav entry whose value is one of these sections' ``index.md``
becomes the section with every generated page, and a value with a ``*`` becomes the sorted
pages of the docs folder that match it (each titled by its first heading). Nothing is written
to the source tree, so the generated pages cannot go stale.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any

import api_pages  # siblings: MkDocs puts the hook's folder on sys.path while loading it
import env_pages
import maths
import predictor_pages
from mkdocs.structure.files import File, Files

log = logging.getLogger("mkdocs.hooks.reach_docs")
#: generated path (under the docs folder) -> page content, filled by `on_config`
_PAGES: dict[str, str] = {}
#: section index page -> the nav entries (``{title: path or entries}``) of its other pages
_SECTIONS: dict[str, list[dict[str, Any]]] = {}
#: the public modules, each with its reference page
_MODULES: set[str] = set()


def _root(config: Any) -> Path:
    return Path(config["config_file_path"]).resolve().parent


def _generate(root: Path) -> None:
    """Every generated page, in `_PAGES`, and the sections' pages, in `_SECTIONS`."""
    _PAGES.clear()
    _SECTIONS.clear()
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    docs_dir = root / "docs"
    for section, generated in (
        ("envs/index.md", env_pages.env_pages(docs_dir)),
        ("predictors/index.md", predictor_pages.predictor_pages(docs_dir)),
    ):
        _PAGES.update(generated)
        _SECTIONS[section] = [
            {_first_heading(text): path} for path, text in generated.items() if path != section
        ]
    pages = api_pages.api_pages(root)
    _MODULES.clear()
    _MODULES.update(p.module for p in pages)
    _PAGES["api/index.md"] = api_pages.api_index(pages)
    _PAGES.update({p.src_uri: p.markdown() for p in pages})
    _SECTIONS["api/index.md"] = [
        {pkg: [{p.module: p.src_uri} for p in pages if p.package == pkg]}
        for pkg in api_pages.PACKAGES
    ]
    changelog = root / "CHANGELOG.md"
    if changelog.is_file():
        # its links are relative to the repository root; the page lives in the docs folder
        text = changelog.read_text(encoding="utf-8")
        _PAGES["changelog.md"] = text.replace("](docs/", "](")


def _first_heading(text: str, default: str = "") -> str:
    for line in text.splitlines():
        if line.startswith("# "):
            return line[2:].replace("`", "").strip()
    return default


def _title(path: Path) -> str:
    return _first_heading(path.read_text(encoding="utf-8"), path.stem)


def _expand(value: Any, docs_dir: Path) -> Any:
    """A nav value (a page, a list or a ``{title: value}`` entry) with its generated sections and
    glob patterns expanded."""
    if isinstance(value, list):
        return [_expand(v, docs_dir) for v in value]
    if isinstance(value, dict):
        return {k: _expand(v, docs_dir) for k, v in value.items()}
    if isinstance(value, str) and value in _SECTIONS:
        return [value, *_SECTIONS[value]]
    if isinstance(value, str) and "*" in value:
        found = sorted(p for p in docs_dir.glob(value) if p.is_file())
        if not found:
            raise ValueError(f"nav pattern {value!r} matches no file under {docs_dir}")
        return [{_title(p): p.relative_to(docs_dir).as_posix()} for p in found]
    return value


def on_config(config: Any) -> Any:
    """Generate the pages and expand the navigation; without the maths renderer (`maths`), its
    script is left out of the pages."""
    _generate(_root(config))
    if maths.mathjax_root() is None:
        config["extra_javascript"] = [
            s for s in config["extra_javascript"] if str(s) != maths.SCRIPT
        ]
        log.info("maths left as TeX: MathJax is not installed; %s", maths.INSTALL)
    if config["nav"] is not None:
        config["nav"] = _expand(config["nav"], Path(config["docs_dir"]))
    return config


def on_files(files: Files, config: Any) -> Files:
    """Add the generated pages and the maths renderer's files (a source file of the same path
    is an error)."""
    added = [File.generated(config, uri, content=text) for uri, text in _PAGES.items()]
    for uri, path in maths.mathjax_files().items():
        added.append(File.generated(config, uri, abs_src_path=str(path)))
    for file in added:
        if files.get_file_from_path(file.src_uri) is not None:
            raise ValueError(f"docs/{file.src_uri} exists but is generated by the docs hook")
        files.append(file)
    return files


def suites_table() -> str:
    """One row per suite of `leaderboard.protocol.suites.SUITES`: version, content hash, tasks."""
    from leaderboard.protocol.suites import SUITES

    rows = ["| suite | version | content hash | tasks |", "|---|---|---|---|"]
    for name, suite in SUITES.items():
        tasks = ", ".join(f"`{t}`" for t in suite.task_names)
        rows.append(f"| `{name}` | {suite.version} | `{suite.content_hash()}` | {tasks} |")
    return "\n".join(rows)


#: marker in a page -> the function whose Markdown replaces it
MARKERS = {"<!-- suites-table -->": suites_table}


#: pages whose wide tables get the whole width (no navigation or contents sidebar)
WIDE_PAGES = ("board/",)


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    """Replace the markers of `MARKERS` in a page by their generated Markdown, link every code
    span naming a public module to its reference page, and give the `WIDE_PAGES` the whole
    width (Material's ``hide`` of the sidebars)."""
    if page.file.src_uri.startswith(WIDE_PAGES):
        page.meta.setdefault("hide", ["navigation", "toc"])
    for marker, make in MARKERS.items():
        if marker in markdown:
            markdown = markdown.replace(marker, make())
    return api_pages.link_modules(markdown, _MODULES, page.file.src_uri)
