"""Fixtures shared by every test."""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session", autouse=True)
def _private_signing_key(tmp_path_factory: pytest.TempPathFactory):
    """No test signs with (or creates) the user's leaderboard key: one temporary key per run
    (a test may set its own)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("REACH_LEADERBOARD_KEY", str(tmp_path_factory.mktemp("key") / "leaderboard.key"))
        yield
