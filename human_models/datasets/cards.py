"""The dataset cards as Markdown (``docs/datasets.md`` is this module's output).

Run ``python -m human_models.datasets.cards docs/datasets.md --summaries`` to write the page
again: the cards, then what ``reach-envs fetch NAME --summary`` prints for every dataset (this
part needs the fetched files; without ``--summaries`` only the cards are written).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from human_models.datasets.registry import DATASETS, DatasetEntry
from human_models.fileio import atomic_write

_HEADER = """# Public recorded datasets

Recorded reaches from public repositories, fetched on demand and converted to a `ReachDataset`
(metres, seconds, a layout fitted to the reaches). Nothing here is redistributed: each file is
downloaded from its owners' repository, pinned to a commit, and its SHA-256 is checked before it
is parsed.

```
reach-envs fetch NAME             # download to $REACH_ENVS_DATA (default ~/.cache/reach-envs)
reach-envs fetch NAME --from PATH # offline: verify and copy a file downloaded by hand
reach-envs fetch NAME --summary   # and print its reaches, targets and subjects
```

```python
from human_models.datasets import load_dataset
ds = load_dataset("kinect_intent")
train, test = ds.split("subject", test_subjects=["B"])
```

This page is generated from `human_models.datasets.DATASETS` and the pinned files
(`python -m human_models.datasets.cards docs/datasets.md --summaries`).
"""

#: The heading of the measured part of the page.
SUMMARIES_HEADING = "## Measured on the pinned files"

_FIELDS = (
    ("Source", "source"),
    ("Reference", "reference"),
    ("Licence", "licence"),
    ("People", "people"),
    ("Reaches", "reaches"),
    ("Targets", "targets"),
    ("Rate", "rate"),
    ("Units", "units"),
    ("Axes", "axes"),
    ("Split", "split"),
)


def card_markdown(entry: DatasetEntry) -> str:
    """One dataset's card as a Markdown section."""
    card = entry.card
    lines = [f"## `{entry.name}`: {card.title}", ""]
    lines += [f"- **{label}**: {getattr(card, field)}" for label, field in _FIELDS]
    lines += [f"- **File**: <{entry.url}>", f"- **SHA-256**: `{entry.sha256}`"]
    lines += [f"- **Note**: {note}" for note in card.notes]
    return "\n".join(lines) + "\n"


def cards_markdown() -> str:
    """The page's cards: the header and every card of `DATASETS`."""
    return "\n".join([_HEADER, *(card_markdown(e) for e in DATASETS.values())])


def summaries_markdown() -> str:
    """The measured part: each dataset's ``--summary`` on its fetched, verified file.

    Raises:
        human_models.datasets.DatasetError: a file is not fetched or not the pinned one.
    """
    from human_models.datasets.fetch import load_dataset
    from human_models.datasets.summary import summary_text

    lines = [
        SUMMARIES_HEADING,
        "",
        "Start spread: SD of the first hand point per axis, pooled within people about each "
        "person's mean start, and of the per-person mean starts between people. Durations are "
        "first to last frame at the card's rate.",
        "",
    ]
    for name in DATASETS:
        lines += [f"### `{name}`", "", "```", f"$ reach-envs fetch {name} --from FILE --summary"]
        lines += [summary_text(load_dataset(name)), "```", ""]
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Write the page to the path in `argv` (default: print it); ``--summaries`` adds the
    measured part."""
    args = list(sys.argv[1:] if argv is None else argv)
    measured = "--summaries" in args
    args = [a for a in args if a != "--summaries"]
    page = cards_markdown() + ("\n" + summaries_markdown() if measured else "")
    if not args:
        print(page, end="")
        return 0
    print(f"wrote {atomic_write(args[0], page)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
