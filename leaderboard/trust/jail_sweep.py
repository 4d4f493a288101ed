"""The sweep of stale jails: folders and cgroups of jails whose parent process is gone."""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path

from leaderboard.trust.jail_procs import _own_cgroup

#: the name prefix of a jail's temporary folder and cgroups, followed by the parent's PID
PREFIX = "reach-sandbox-"
_SWEPT: list[bool] = []


def _owner_gone(name: str) -> bool:
    """`name` is ``reach-sandbox-PID-...`` and process PID no longer exists."""
    pid = name[len(PREFIX) :].split("-", 1)[0]
    if not pid.isdigit():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except OSError:
        return False
    try:  # a zombie is gone too
        return Path(f"/proc/{pid}/stat").read_text().rsplit(") ", 1)[1].startswith("Z")
    except (OSError, IndexError):
        return False


def sweep_stale(force: bool = False) -> None:
    """Remove the cgroups and temporary directories of jails whose parent process is gone (a
    parent killed with SIGKILL cannot clean up after itself). Once per process unless
    `force`."""
    if _SWEPT and not force:
        return
    _SWEPT.append(True)
    for d in Path(tempfile.gettempdir()).glob(PREFIX + "*"):
        if _owner_gone(d.name):
            shutil.rmtree(d, ignore_errors=True)
    for ctrl in ("memory", "pids"):
        rel = _own_cgroup(ctrl)
        for d in Path(f"/sys/fs/cgroup/{ctrl}", (rel or "/").lstrip("/")).glob(PREFIX + "*"):
            if _owner_gone(d.name):
                with contextlib.suppress(OSError):
                    d.rmdir()
