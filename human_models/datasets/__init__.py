"""Public recorded datasets: a registry of files pinned to a commit and a SHA-256, fetched on
demand (``reach-envs fetch NAME``) and converted to a `ReachDataset` (`load_dataset`).

Each entry of `DATASETS` names its file's address (a GitHub repository at a commit), the file's
SHA-256, a converter and a dataset card (`human_models.datasets.cards`, ``docs/datasets.md``).
Files go to ``$REACH_ENVS_DATA`` (default ``~/.cache/reach-envs``); a file is verified before it
is kept and again before it is parsed. The files are not redistributed.
"""

from human_models.datasets.fetch import (
    DATA_ENV,
    data_home,
    dataset_path,
    fetch,
    load_dataset,
    verify,
)
from human_models.datasets.registry import (
    DATASETS,
    ChecksumError,
    DatasetCard,
    DatasetEntry,
    DatasetError,
    DatasetMissingError,
    DownloadError,
    get_entry,
)

__all__ = [
    "DATASETS",
    "DATA_ENV",
    "ChecksumError",
    "DatasetCard",
    "DatasetEntry",
    "DatasetError",
    "DatasetMissingError",
    "DownloadError",
    "data_home",
    "dataset_path",
    "fetch",
    "get_entry",
    "load_dataset",
    "verify",
]
