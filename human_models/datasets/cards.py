"""The dataset cards as Markdown (``docs/datasets.md`` is this module's output).

Run ``python -m human_models.datasets.cards docs/datasets.md`` to write the page again.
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

This page is generated from `human_models.datasets.DATASETS`
(`python -m human_models.datasets.cards docs/datasets.md`).
"""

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
    """The whole page: the header and every card of `DATASETS`."""
    return "\n".join([_HEADER, *(card_markdown(e) for e in DATASETS.values())])


def main(argv: Sequence[str] | None = None) -> int:
    """Write the page to the path in `argv` (default: print it)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print(cards_markdown(), end="")
        return 0
    print(f"wrote {atomic_write(args[0], cards_markdown())}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
