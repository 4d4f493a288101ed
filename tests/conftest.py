"""Fixtures shared by every test."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

# Property tests draw the same examples on every run and machine (a failure reproduces, and CI
# cannot go red by chance); `HYPOTHESIS_PROFILE=explore` searches new examples.
settings.register_profile("repeatable", derandomize=True, database=None)
settings.register_profile("explore")
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "repeatable"))

#: the variables the hostile fixtures (``tests/fixtures/attacks``) read their targets from; the
#: jail passes a child only what the operator lists (``leaderboard.trust.jail.CHILD_ENV_EXTRA``)
ATTACK_ENV = ("FILES", "MARKER", "STORE", "SECRET_FILE", "MB", "PORT")


@pytest.fixture(scope="session", autouse=True)
def _private_signing_key(tmp_path_factory: pytest.TempPathFactory):
    """No test signs with (or creates) the user's leaderboard key: one temporary key per run
    (a test may set its own). The attack fixtures' variables are passed to the jailed child."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("REACH_LEADERBOARD_KEY", str(tmp_path_factory.mktemp("key") / "leaderboard.key"))
        mp.setenv("REACH_LEADERBOARD_CHILD_ENV", ",".join(f"REACH_ATTACK_{n}" for n in ATTACK_ENV))
        yield
