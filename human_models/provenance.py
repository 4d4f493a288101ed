"""What a result was computed with: the dependency lock, how the installed packages compare with
it, and the machine (CPU) the numbers ran on.

The lock is ``requirements.lock`` at the repository's root (every package of the dependency set,
pinned with its hashes; ``scripts/lock.sh`` refreshes it). An install outside a checkout has no
lock, and then `lock_digest` is None. `lock_mismatches` lists every way the installed set
differs from the lock (another version, a locked package missing, a package the lock does not
hold). Nothing here imports torch or numpy.
"""

from __future__ import annotations

import hashlib
import os
import platform
import re
import sysconfig
from importlib import metadata
from pathlib import Path
from typing import Any

#: the lock's file name, at the repository's root
LOCK_NAME = "requirements.lock"
#: the distribution of this project (installed from the checkout, not from the lock)
PROJECT_DIST = "reach-envs"
_PIN = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==([^\s\\;]+)")


def normalize(name: str) -> str:
    """A distribution name in its canonical form (PEP 503: lower case, runs of ``-_.`` as ``-``)."""
    return re.sub(r"[-_.]+", "-", name).lower()


def lock_path() -> Path | None:
    """The lock of the checkout this package runs from, or None (an install without one)."""
    path = Path(__file__).resolve().parents[1] / LOCK_NAME
    return path if path.is_file() else None


def read_lock(path: str | os.PathLike[str]) -> dict[str, str]:
    """The pins of a lock file: canonical name -> version (``name==version`` lines).

    Raises:
        ValueError: the file holds no pin (not a lock).
    """
    pins = {}
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        m = _PIN.match(line)
        if m:
            pins[normalize(m[1])] = m[2]
    if not pins:
        raise ValueError(f"{path}: no `name==version` line; refresh it with bash scripts/lock.sh")
    return pins


def lock_digest(path: str | os.PathLike[str] | None = None) -> str | None:
    """SHA-256 (hex) of the lock file (default: `lock_path`), or None without a lock."""
    path = lock_path() if path is None else Path(path)
    if path is None:
        return None
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def installed_versions() -> dict[str, str]:
    """Every distribution installed in this interpreter's site-packages: canonical name ->
    version (not what a package adds to ``sys.path`` at run time, such as Ray's bundled
    third-party folder)."""
    paths = sysconfig.get_paths()
    out = {}
    for dist in metadata.distributions(path=sorted({paths["purelib"], paths["platlib"]})):
        name = dist.metadata["Name"]
        if name:
            out[normalize(name)] = dist.version
    return out


def lock_mismatches(path: str | os.PathLike[str] | None = None) -> list[str]:
    """Each difference between the installed packages and the lock, as a sentence (empty: the
    install is the lock's); the project itself is not compared. Without a lock: empty."""
    path = lock_path() if path is None else Path(path)
    if path is None:
        return []
    pins, have = read_lock(path), installed_versions()
    have.pop(PROJECT_DIST, None)
    out = [
        f"{n}: installed {have[n]}, locked {v}" if n in have else f"{n}: locked {v}, not installed"
        for n, v in sorted(pins.items())
        if have.get(n) != v
    ]
    out += [f"{n}: installed {have[n]}, not in the lock" for n in sorted(set(have) - set(pins))]
    return out


def cpu_model() -> str:
    """The CPU's model name (Linux ``/proc/cpuinfo``; else what `platform` says)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine() -> dict[str, Any]:
    """What the numbers ran on: the CPU's model and count, and the BLAS kernel variable of
    numpy's OpenBLAS where set (it picks another kernel, so other last bits)."""
    out: dict[str, Any] = {"cpu": cpu_model(), "cpu_count": os.cpu_count()}
    out["openblas_coretype"] = os.environ.get("OPENBLAS_CORETYPE")
    return out


def environment(packages: dict[str, str], kernels: dict[str, Any] | None = None) -> dict[str, Any]:
    """The ``environment`` block of a result record: Python, platform, the given package
    versions, the lock's digest, whether the install equals the lock, the machine and (given)
    the pinned numerical kernels (`baselines.determinism.kernel_pins`)."""
    path = lock_path()
    return {
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": packages,
        "lock_sha256": lock_digest(path),
        "lock_matches": None if path is None else not lock_mismatches(path),
        "machine": {**machine(), "kernels": kernels},
    }
