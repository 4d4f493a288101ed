"""Reading the package's own ``.npz`` datasets (`ReachDataset.save`) as recorded data."""

from __future__ import annotations

from pathlib import Path

from human_models.data import ReachDataset
from human_models.errors import RecordedDataError
from human_models.layouts import Layout


def load_npz(path: Path, layout: Layout | None) -> ReachDataset:
    """The dataset saved at `path`; with `layout`, its targets are checked against it and the
    reaches and the dataset take that layout.

    Raises:
        RecordedDataError: a malformed file or a target outside `layout`.
    """
    ds = ReachDataset.load(path)
    if layout is None:
        return ds
    k = layout.n_targets
    for i, tr in enumerate(ds):
        if not 0 <= tr.target < k:
            raise RecordedDataError(
                path,
                f"trajectory {i}, field 'target'",
                f"target {tr.target} out of range for layout {layout.name!r} with {k} targets "
                f"(0..{k - 1})",
            )
    return ReachDataset([tr.replace(layout=layout.name) for tr in ds], layout, ds.meta)
