"""Names and text a submitter controls, on their way to a page.

A display name is NFKC-normalised and refused when it holds a control, format (bidi overrides,
zero-width joiners...), separator or unassigned character, or is longer than `MAX_NAME_CHARS`
(`clean_name`). Two names are the same board row when their confusables skeletons are equal
(`skeleton`, after Unicode TS #39: every character mapped to its prototype from the Unicode
confusables data of the ``confusable-homoglyphs`` package, case folded, letters and digits kept), so
``рft`` (Cyrillic р) is ``pft``. `md_text` escapes any text of a record (a name, a failure message)
for a Markdown page and for the HTML page that renders the same cells
(`leaderboard.publish.board.inline_markdown` decodes what it encodes). `terminal_text` makes any
such text safe to print (every failure's detail passes through it).
"""

from __future__ import annotations

import html
import unicodedata
from functools import lru_cache

#: longest display name, characters (after normalisation)
MAX_NAME_CHARS = 64
#: characters a Markdown cell must not carry raw: HTML, `*` emphasis, code, links, cell breaks
_MD_SPECIAL = "&<>|*`[]\\"
_BIDI_CONTROLS = {"LRE", "RLE", "LRO", "RLO", "PDF", "LRI", "RLI", "FSI", "PDI"}


@lru_cache(maxsize=1)
def _confusables() -> dict[str, list[str]]:
    """Character -> its confusable characters (Unicode's confusables.txt, both ways)."""
    try:
        from confusable_homoglyphs import utils
    except ImportError:
        raise ImportError(
            "comparing board names needs the Unicode confusables data of the "
            "confusable-homoglyphs package: pip install confusable-homoglyphs==3.3.1"
        ) from None
    data = utils.load("confusables.json")
    return {k: [h["c"].strip("\u200e\u200f") for h in v] for k, v in data.items()}


def _prototype(ch: str) -> str:
    """The ASCII letter or digit `ch` is confusable with (the smallest, so a pair maps to one
    prototype), else `ch` itself."""
    if ch.isascii():
        cands = [ch, *(c for c in _confusables().get(ch, []) if c.isascii() and c.isalnum())]
        return min(cands)
    ascii_ = [c for c in _confusables().get(ch, []) if len(c) == 1 and c.isascii() and c.isalnum()]
    return _prototype(min(ascii_)) if ascii_ else ch


def skeleton(name: str) -> str:
    """The confusables skeleton of `name` as board rows compare it: NFKC, decomposed without
    marks, each character mapped to its prototype (`_prototype`; tried again on its case
    fold), case folded, then letters and digits only (``PFT``, ``p-f-t``, ``рft`` with a
    Cyrillic р and ``pft`` are one name)."""
    text = unicodedata.normalize("NFKD", unicodedata.normalize("NFKC", name))
    out = []
    for ch in text:
        if unicodedata.combining(ch):
            continue
        proto = _prototype(ch)
        if proto == ch:
            proto = "".join(_prototype(c) for c in ch.casefold())
        out.append(proto.casefold())
    return "".join(c for c in "".join(out) if c.isalnum())


def _bad_char(ch: str) -> bool:
    cat = unicodedata.category(ch)
    if ch == " ":
        return False
    return cat[0] in "CZ" or unicodedata.bidirectional(ch) in _BIDI_CONTROLS


def clean_name(name: str) -> str:
    """`name` NFKC-normalised and stripped; raises `ValueError` naming the problem and the fix
    for a control, format, bidi-override, separator or unassigned character, or a name longer
    than `MAX_NAME_CHARS`."""
    text = unicodedata.normalize("NFKC", str(name)).strip()
    bad = sorted({f"U+{ord(c):04X}" for c in text if _bad_char(c)})
    if bad:
        raise ValueError(
            f"the name {name!r} holds control, format or bidi characters ({', '.join(bad)}); "
            "use visible letters, digits, spaces and punctuation only"
        )
    if len(text) > MAX_NAME_CHARS:
        raise ValueError(f"the name has {len(text)} characters; use at most {MAX_NAME_CHARS}")
    return text


def md_text(text: object) -> str:
    """`text` safe in a Markdown cell and in the HTML page: one line (control characters and
    line breaks become spaces) and every character of `_MD_SPECIAL` as a numeric HTML entity
    (no tag, no emphasis, no link, no cell break)."""
    one_line = "".join(" " if unicodedata.category(c)[0] in "CZ" else c for c in str(text))
    return "".join(f"&#{ord(c)};" if c in _MD_SPECIAL else c for c in one_line)


def terminal_text(text: object) -> str:
    """`text` safe on a terminal, in a log and in a record: line breaks and tabs stay, every
    other control, format or bidi character (escape sequences, carriage returns, bells,
    overrides) is written as its Python escape (``\\x1b``, ``\\r``, ``\\u202e``), so text a
    submission controls cannot move the cursor, recolour the screen or fake a line."""
    out = []
    for c in str(text):
        hidden = unicodedata.category(c) in ("Cc", "Cf", "Cs", "Co")
        if c in "\n\t" or not (hidden or unicodedata.bidirectional(c) in _BIDI_CONTROLS):
            out.append(c)
        else:
            out.append(c.encode("unicode_escape", "backslashreplace").decode("ascii"))
    return "".join(out)


def md_unescape(text: str) -> str:
    """The text `md_text` encoded (its numeric entities decoded)."""
    return html.unescape(text)
