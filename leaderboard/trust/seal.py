"""Hidden test sets: the secret of an official (sealed) run and the seeds derived from it.

The suites' seeds are public, so a submission could regenerate a task's test reaches. An official
run gives the leaderboard a secret; every task's synthesis and split seeds are then derived from
its public seed and the secret (`data_seeds`), which stays in the scoring process (`load_seal`
wipes it from the environment; `protect_process` keeps other processes out of its memory).
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from dataclasses import dataclass, field
from pathlib import Path

#: the environment variable holding the secret of an official (sealed) run
SECRET_ENV = "REACH_LEADERBOARD_SECRET"
#: the shortest secret accepted (its SHA-256 is published, so it must not be guessable)
MIN_SECRET_CHARS = 16
#: tags of the derived seeds: the synthesis (and sensor) seed and the split (and subsample) seed
SYNTHESIS_TAG, SPLIT_TAG = 0x5EA1, 0x5B17


@dataclass(frozen=True, repr=False)
class Seal:
    """The secret of an official run, reduced to what the parent needs (never the secret).

    The data seeds of a sealed task are ``SeedSequence([seed, tag, key])`` with ``key`` the
    SHA-256 of a domain prefix and the secret, so the published fingerprint (the SHA-256 of the
    secret itself) does not give them away.

    Attributes:
        key: 256-bit integer the seeds are derived from (keep it in the parent).
        fingerprint: SHA-256 (hex) of the secret, recorded in every sealed result.
        files: the secret's file, when it came from one (hidden from every sandbox).
    """

    key: int
    fingerprint: str
    files: tuple[str, ...] = field(default=(), compare=False)

    def __repr__(self) -> str:
        return f"Seal(fingerprint={self.fingerprint[:12]}...)"

    @classmethod
    def from_secret(cls, secret: str | bytes) -> Seal:
        """The seal of `secret` (at least `MIN_SECRET_CHARS` characters, else `ValueError`)."""
        raw = secret.encode("utf-8") if isinstance(secret, str) else bytes(secret)
        raw = raw.strip()
        if len(raw) < MIN_SECRET_CHARS:
            raise ValueError(
                f"the leaderboard secret has {len(raw)} characters; use at least "
                f"{MIN_SECRET_CHARS} random ones (e.g. `openssl rand -hex 32`)"
            )
        key = hashlib.sha256(b"reach-envs/leaderboard-seal/v1\0" + raw).digest()
        return cls(int.from_bytes(key, "big"), hashlib.sha256(raw).hexdigest())

    def seed(self, seed: int, tag: int) -> int:
        """The hidden 63-bit seed standing for public `seed` under `tag`."""
        import numpy as np

        ss = np.random.SeedSequence([int(seed), int(tag), self.key])
        return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


def data_seeds(seed: int, seal: Seal | None) -> tuple[int, int]:
    """(synthesis seed, split seed) of public `seed`: both `seed` itself without a seal (the
    committed boards), else the seal's hidden seeds."""
    if seal is None:
        return seed, seed
    return seal.seed(seed, SYNTHESIS_TAG), seal.seed(seed, SPLIT_TAG)


def _wipe_environ_value(name: str) -> None:
    """Overwrite the value of `name` in the C environment with zero bytes, where the process's
    initial environment lives (what ``/proc/<pid>/environ`` shows to other processes)."""
    import ctypes

    try:
        env = ctypes.POINTER(ctypes.c_void_p).in_dll(ctypes.CDLL(None), "environ")
    except (OSError, ValueError, AttributeError):  # no C environ to reach (not POSIX)
        return
    prefix = name.encode() + b"="
    i = 0
    while env[i]:
        entry = ctypes.string_at(env[i])
        if entry.startswith(prefix):
            ctypes.memset(env[i] + len(prefix), 0, len(entry) - len(prefix))
        i += 1


def protect_process() -> None:
    """Make this process non-dumpable (``prctl(PR_SET_DUMPABLE, 0)``, Linux), so that other
    processes of its user cannot read its memory or environment through ``/proc`` or ptrace; a
    no-op where the C library has no ``prctl``. Every process that holds a seal calls it."""
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(4, 0, 0, 0, 0)  # PR_SET_DUMPABLE = 4
    except (OSError, AttributeError):
        pass


def load_seal(secret_file: str | os.PathLike[str] | None = None) -> Seal | None:
    """The seal of an official run: from `secret_file` (its text), else from ``$SECRET_ENV``,
    else None (public seeds). The variable is removed from this process's environment, so no
    child process inherits it.

    Raises:
        ValueError: the file cannot be read, or the secret is too short.
    """
    _wipe_environ_value(SECRET_ENV)
    secret = os.environ.pop(SECRET_ENV, None)
    files: tuple[str, ...] = ()
    if secret_file is not None:
        try:
            secret = Path(secret_file).read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"--secret-file {str(secret_file)!r}: cannot read it ({exc})") from exc
        files = (os.path.realpath(secret_file),)
    return dataclasses.replace(Seal.from_secret(secret), files=files) if secret else None
