"""The jail's process tree and cgroups, as the parent sees them (Linux; only the standard
library): the memory and process cgroups of one jail, the live descendants of a process and
their summed resident memory."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path


def _own_cgroup(controller: str) -> str | None:
    """This process's cgroup path in `controller`'s hierarchy ("" names cgroup v2)."""
    try:
        lines = Path("/proc/self/cgroup").read_text().splitlines()
    except OSError:
        return None
    for line in lines:
        _, ctrls, path = line.split(":", 2)
        if (controller == "" and ctrls == "") or controller in ctrls.split(","):
            return path
    return None


def _make_group(root: str, controller: str, name: str, settings: dict[str, str]) -> Path | None:
    """A new cgroup below this process's own one with `settings` written, or None."""
    rel = _own_cgroup(controller)
    base = Path(root) / (rel or "/").lstrip("/")
    if rel is None or not (base / "cgroup.procs").exists():
        return None
    path = base / name
    try:
        path.mkdir()
    except OSError:
        return None
    try:
        for key, value in settings.items():
            (path / key).write_text(value)
    except OSError:
        with contextlib.suppress(OSError):
            path.rmdir()
        return None
    return path


def _cgroups(memory_mb: int, nproc: int, name: str) -> dict[str, Path]:
    """The jail's cgroups: ``memory`` and ``pids`` (v2 where its controllers are delegated to
    this process's cgroup, else v1), each only where one can be made."""
    out: dict[str, Path] = {}
    v2 = "/sys/fs/cgroup/unified" if Path("/sys/fs/cgroup/unified").is_dir() else "/sys/fs/cgroup"
    rel = _own_cgroup("")
    try:
        delegated = (Path(v2) / (rel or "/").lstrip("/") / "cgroup.subtree_control").read_text()
    except OSError:
        delegated = ""
    want = {"memory": str(memory_mb << 20), "pids": str(nproc)}
    for ctrl, limit in want.items():
        if ctrl == "memory" and memory_mb <= 0:
            continue
        key = "memory.max" if ctrl == "memory" else "pids.max"
        group = None
        if ctrl in delegated.split():
            group = _make_group(v2, "", f"{name}-{ctrl}", {key: limit})
        if group is None:
            key = "memory.limit_in_bytes" if ctrl == "memory" else "pids.max"
            group = _make_group(f"/sys/fs/cgroup/{ctrl}", ctrl, name, {key: limit})
        if group is not None:
            out[ctrl] = group
    return out


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").glob("*/children"):
        with contextlib.suppress(OSError, ValueError):
            out += [int(c) for c in task.read_text().split()]
    return out


def tree(pid: int) -> list[int]:
    """`pid` and all its live descendants (from ``/proc``)."""
    seen, frontier = [pid], [pid]
    while frontier:
        frontier = [c for p in frontier for c in _children(p) if c not in seen]
        seen += frontier
    return seen


def _rss_mb(pids: list[int]) -> float:
    page = os.sysconf("SC_PAGE_SIZE") if hasattr(os, "sysconf") else 4096
    total = 0
    for p in pids:
        with contextlib.suppress(OSError, ValueError, IndexError):
            total += int(Path(f"/proc/{p}/statm").read_text().split()[1])
    return total * page / 2**20
