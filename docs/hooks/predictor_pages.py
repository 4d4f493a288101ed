"""The predictor pages: one per name of the registry (`baselines.available()`).

A page holds the method as its module docstring describes it (with the paper it follows), the
class docstring, the options of its config class with their defaults and presets, and links to
the results pages that report it. A predictor registered in `baselines.registry` gets its page
at the next build.
"""

from __future__ import annotations

import dataclasses
import inspect
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from docstring_sections import cell

_ATTR = re.compile(r"^(?P<names>[A-Za-z_]\w*(?:\s*,\s*[A-Za-z_]\w*)*)\s*:\s*(?P<text>.*)$")


@dataclass(frozen=True)
class ResultsPage:
    """A results page of the docs folder: its path (relative to the docs folder), its title
    and its text."""

    path: str
    title: str
    text: str

    @property
    def topic(self) -> str:
        """The part of the file name after ``results_``."""
        return Path(self.path).stem.removeprefix("results_")


def results_pages(docs_dir: Path) -> list[ResultsPage]:
    """Every ``docs/results_*.md``, sorted by name."""
    pages = []
    for path in sorted(docs_dir.glob("results_*.md")):
        text = path.read_text(encoding="utf-8")
        title = next((ln[2:].strip() for ln in text.splitlines() if ln.startswith("# ")), path.stem)
        pages.append(ResultsPage(path.name, title, text))
    return pages


def _words(text: str) -> set[str]:
    """Lower-case words of `text`, with ``-`` read as ``_`` (``LTD-GCN`` -> ``ltd_gcn``)."""
    return set(re.findall(r"[a-z0-9_]+", text.lower().replace("-", "_")))


def related_results(name: str, module: str, pages: list[ResultsPage]) -> list[ResultsPage]:
    """The results pages of predictor `name` (defined in `module`), its own first.

    Its own: the page's topic is the name, its module's last part or the name's first word
    (``results_fst.md`` for ``fst_trans``), or its title names it. Then the pages that name it
    in code (`` `name` ``) or, for a name of two words or more, in their text.
    """
    own_topics = {name, module.rpartition(".")[2], name.split("_")[0]}
    own = [p for p in pages if p.topic in own_topics or name in _words(p.title)]
    other = [
        p
        for p in pages
        if p not in own and (f"`{name}`" in p.text or ("_" in name and name in _words(p.text)))
    ]
    return own + other


def attribute_docs(doc: str | None) -> dict[str, str]:
    """Name -> description of the ``Attributes:`` section of a Google-style docstring (a line
    ``a, b: ...`` documents both names)."""
    lines = inspect.cleandoc(doc or "").splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.strip() == "Attributes:"), None)
    if start is None:
        return {}
    out: dict[str, str] = {}
    names: list[str] = []
    indent: int | None = None
    for line in lines[start + 1 :]:
        if not line.strip():
            continue
        depth = len(line) - len(line.lstrip())
        indent = depth if indent is None else indent
        m = _ATTR.match(line.strip())
        if depth < indent or depth == 0:
            break
        if depth == indent and m is not None:
            names = [n.strip() for n in m["names"].split(",")]
            out.update(dict.fromkeys(names, m["text"]))
        elif names:
            out.update({n: f"{out[n]} {line.strip()}" for n in names})
    return out


def _value(value: Any) -> str:
    return "`" + repr(value).replace("`", "'") + "`"


def config_table(cls: type) -> list[str]:
    """The options of `cls.config_cls`: type, default, each preset's value and description."""
    config = cls.config_cls
    if not dataclasses.is_dataclass(config) or not dataclasses.fields(config):
        return ["No options.", ""]
    docs = attribute_docs(config.__doc__)
    presets = {k: v for k, v in sorted(cls.presets.items())}
    header = ("option", "type", "default", *(f"`{p}` preset" for p in presets), "description")
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for f in dataclasses.fields(config):
        if f.default is not dataclasses.MISSING:
            default = f.default
        elif f.default_factory is not dataclasses.MISSING:
            default = f.default_factory()
        else:
            default = None
        kind = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", str(f.type))
        values = [_value(p[f.name]) if f.name in p else "" for p in presets.values()]
        row = (f"`{f.name}`", f"`{kind}`", _value(default), *values, docs.get(f.name, ""))
        out.append("| " + " | ".join(cell(c) for c in row) + " |")
    return [*out, ""]


def summary(doc: str | None) -> str:
    """The first paragraph of a docstring, on one line."""
    return " ".join(inspect.cleandoc(doc or "").partition("\n\n")[0].split())


def _kind(cls: type) -> str:
    if getattr(cls, "uses_label", False):
        return "upper bound: reads the label (`uses_label = True`), never a baseline"
    if not getattr(cls, "requires_fit", True):
        return "training-free (`requires_fit = False`: `fit` only records the layout)"
    return "learned (fitted on the training reaches)"


def predictor_page(name: str, cls: type, module: str, results: list[ResultsPage]) -> str:
    """The page of predictor `name`, of class `cls`, registered by `module`."""
    doc = inspect.cleandoc(cls.__doc__ or "")
    path = f"{cls.__module__}.{cls.__qualname__}"
    out = [f"# `{name}`", "", summary(doc), ""]
    out += [
        "| | |",
        "|---|---|",
        f"| class | [`{path}`][{path}] |",
        f"| module | [`{module}`][{module}] |",
        f"| kind | {_kind(cls)} |",
        f"| presets | {', '.join(f'`{p}`' for p in sorted(cls.presets)) or 'none'} |",
        "",
    ]
    out += [
        "```python",
        "import baselines",
        "",
        f'predictor = baselines.make("{name}", preset="tiny")  # or no preset: the defaults',
        "```",
        "",
    ]
    method = inspect.cleandoc(sys.modules[module].__doc__ or "")
    if method:
        out += ["## Method", "", method, ""]
    if doc and cls.__module__ != module:
        out += [f"## `{cls.__qualname__}`", "", doc, ""]
    elif "\n\n" in doc:
        out += [f"## `{cls.__qualname__}`", "", doc.partition("\n\n")[2].strip(), ""]
    out += ["## Options", "", *config_table(cls)]
    out += ["## Results", ""]
    out += [f"- [{p.title}](../{p.path})" for p in results]
    out += ["- [The committed leaderboard](../board/LEADERBOARD.md)", ""]
    return "\n".join(out)


def predictors_index(rows: list[tuple[str, type]]) -> str:
    """The overview: one row per registered predictor."""
    out = [
        "# Predictors",
        "",
        "Every predictor of the registry (`baselines.available()`), in the contract of "
        "`baselines.Predictor`; `baselines.make(name, preset=None, **options)` builds one.",
        "",
        "| name | what it is | kind |",
        "|---|---|---|",
    ]
    for name, cls in rows:
        out.append(f"| [`{name}`]({name}.md) | {cell(summary(cls.__doc__))} | {cell(_kind(cls))} |")
    return "\n".join([*out, ""])


def predictor_pages(docs_dir: Path) -> dict[str, str]:
    """Path -> content of the overview and of every registered predictor's page (importing
    every predictor module, torch included)."""
    import baselines
    from baselines.registry import BUILTINS

    results = results_pages(docs_dir)
    rows = [(name, baselines.get(name)) for name in baselines.available()]
    pages = {"predictors/index.md": predictors_index(rows)}
    for name, cls in rows:
        module = BUILTINS.get(name, cls.__module__)
        own = related_results(name, module, results)
        pages[f"predictors/{name}.md"] = predictor_page(name, cls, module, own)
    return pages
