"""Read a Gymnasium-style class docstring: ``## Title`` sections and their bullet items.

The env docstring (`reach_envs.env.ReachEnv`) is the one description of the observation, the
action and the reward; the docs tables are parsed from it. The parser is lenient: a section it
does not know is kept as text, a bullet it cannot split into names and a description is kept
whole, and text before or after a list stays beside the table.
"""

from __future__ import annotations

import inspect
import re
from dataclasses import dataclass, field

_HEADING = re.compile(r"^#{2,3}\s+(?P<title>\S.*?)\s*#*\s*$")
_BULLET = re.compile(r"^(?P<indent>\s*)[-*+]\s+(?P<text>\S.*)$")
_CODE = r"``[^`]+``|`[^`]+`"
_PAREN = r"\((?:[^()]|\([^()]*\))*\)"
#: one name of an item's head: a code span, optionally followed by its parenthesis
_NAME = re.compile(rf"(?P<name>{_CODE})\s*(?P<paren>{_PAREN})?")
#: an item's head: names (each maybe with a parenthesis), separated by commas, "and" or "/"
_HEAD = re.compile(
    rf"^(?P<head>(?:{_CODE})\s*(?:{_PAREN})?(?:\s*(?:,|and|/|or)\s*(?:{_CODE})\s*(?:{_PAREN})?)*)"
    r"\s*:\s*(?P<rest>.*)$",
    re.S,
)


@dataclass(frozen=True)
class Item:
    """One bullet: its names (code spans, without backticks), each name's parenthesis (its text
    without the brackets, or ``""``) and the description. A bullet without a recognised head has
    no names and its whole text as the description."""

    names: tuple[str, ...]
    parens: tuple[str, ...]
    description: str


@dataclass(frozen=True)
class Section:
    """One ``## Title`` section: its text before the first bullet, its bullets and its text
    after the list."""

    title: str
    intro: str = ""
    items: tuple[Item, ...] = ()
    outro: str = ""
    body: str = ""


@dataclass
class _Lines:
    intro: list[str] = field(default_factory=list)
    items: list[list[str]] = field(default_factory=list)
    outro: list[str] = field(default_factory=list)


def sections(doc: str | None) -> dict[str, Section]:
    """The sections of a docstring, by title in their order; the text before the first heading
    is the section ``""``. Headings are ``##`` or ``###`` lines; titles keep their case."""
    text = inspect.cleandoc(doc or "")
    found: dict[str, list[str]] = {"": []}
    current = ""
    for line in text.splitlines():
        m = _HEADING.match(line)
        if m:
            current = m["title"]
            found.setdefault(current, [])
        else:
            found[current].append(line)
    return {title: parse_section(title, "\n".join(lines)) for title, lines in found.items()}


def parse_section(title: str, body: str) -> Section:
    """Split a section's body into its intro, its first bullet list and the text after it."""
    parts = _Lines()
    indent: int | None = None
    for line in body.splitlines():
        m = _BULLET.match(line)
        depth = len(line) - len(line.lstrip())
        if parts.outro or (indent is None and m is None):
            (parts.outro if parts.outro or parts.items else parts.intro).append(line)
        elif m is not None and (indent is None or len(m["indent"]) == indent):
            indent = len(m["indent"])
            parts.items.append([m["text"]])
        elif line.strip() and depth > (indent or 0):
            parts.items[-1].append(line.strip())
        elif not line.strip():
            continue
        else:
            parts.outro.append(line)
    items = tuple(parse_item(" ".join(lines)) for lines in parts.items)
    return Section(
        title, _join(parts.intro), items, _join(parts.outro), inspect.cleandoc(body).strip()
    )


def parse_item(text: str) -> Item:
    """One bullet's text as its names, their parentheses and its description.

    ``"``hand`` (W, 3): the last W ..."`` gives names ``("hand",)``, parens ``("W, 3",)``;
    ``"``robot_q`` (7,), ``robot_qd`` (7,): ..."`` gives two names with one paren each.
    """
    text = " ".join(text.split())
    m = _HEAD.match(text)
    if m is None:
        return Item((), (), text)
    names, parens = [], []
    for n in _NAME.finditer(m["head"]):
        names.append(n["name"].strip("`"))
        parens.append((n["paren"] or "()")[1:-1].strip())
    return Item(tuple(names), tuple(parens), m["rest"].strip())


def _join(lines: list[str]) -> str:
    return inspect.cleandoc("\n".join(lines)).strip()


def cell(text: str) -> str:
    """`text` as one Markdown table cell: one line, pipes escaped."""
    return " ".join(text.split()).replace("|", "\\|")
