"""Shared fixtures: small datasets built once per test run (read-only: do not mutate them)."""

from __future__ import annotations

import pytest

from human_models import ReachDataset


@pytest.fixture(scope="session")
def toy_sort_bins() -> ReachDataset:
    """Toy minimum-jerk reaches on `sort_bins` (`tests/_toy.py`; fast, no synthesis)."""
    from tests._toy import toy_dataset

    return toy_dataset("sort_bins", seed=0)
