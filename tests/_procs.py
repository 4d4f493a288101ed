"""Process helpers of the tests that kill a leaderboard run (Linux `/proc`)."""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path


def live(pids: set[int]) -> set[int]:
    """The pids of `pids` that are still running (not gone, not zombies)."""
    out = set()
    for p in pids:
        try:
            state = Path(f"/proc/{p}/stat").read_text().rsplit(") ", 1)[1].split()[0]
        except (OSError, IndexError):
            continue
        if state != "Z":
            out.add(p)
    return out


def kill_and_collect(
    parent: subprocess.Popen, survivors: Callable[[], set[int]], timeout_s: float
) -> set[int]:
    """SIGKILL `parent`, wait up to `timeout_s` for `survivors()` to be empty, then kill and
    return whatever is left (the test asserts it is empty)."""
    parent.send_signal(signal.SIGKILL)
    parent.wait(timeout=30)
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and survivors():
        time.sleep(0.2)
    left = survivors()
    for p in left:
        os.kill(p, signal.SIGKILL)
    return left
