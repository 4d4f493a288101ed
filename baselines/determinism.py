"""Torch numerics that do not depend on the CPU they run on.

torch picks its vector kernels (ATen's, MKL's BLAS, oneDNN's) by the CPU's instruction set, and
a kernel of another width sums in another order: the last bits of a float differ, and a trained
network, its beliefs and a commit rule tuned on them can differ visibly. `pin_kernels` fixes
each library's choice (ATen's and oneDNN's to AVX2, which every x86-64 CPU of the last decade
has; MKL's to its vendor-independent branch) through the variables the libraries read when
they load, so it must run before torch is imported;
``import baselines`` calls it. `deterministic` then fixes torch's thread count and turns on its
deterministic algorithms while a network trains.

Where the CPU lacks AVX2 (or is not x86-64) nothing is pinned and `kernel_pins` says so; a
result's ``environment.machine`` block records what held.
"""

from __future__ import annotations

import os
import platform
import sys
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

#: each library's variable and the level it is pinned to
KERNEL_ENV: dict[str, str] = {
    "ATEN_CPU_CAPABILITY": "avx2",  # ATen's vectorised kernels
    # MKL's BLAS/LAPACK branch (its conditional numerical reproducibility): COMPATIBLE is the
    # one branch MKL documents as the same on Intel and non-Intel CPUs (on the latter, AVX2
    # falls back to AUTO, which picks by the CPU)
    "MKL_CBWR": "COMPATIBLE",
    "ONEDNN_MAX_CPU_ISA": "AVX2",  # oneDNN's kernels
}


def cpu_has_avx2() -> bool:
    """Whether this is an x86-64 CPU with AVX2 and FMA (Linux ``/proc/cpuinfo``)."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return False
    try:
        flags = next(
            line.split(":", 1)[1].split()
            for line in Path("/proc/cpuinfo").read_text().splitlines()
            if line.startswith("flags")
        )
    except (OSError, StopIteration):
        return False
    return "avx2" in flags and "fma" in flags


def pin_kernels() -> bool:
    """Set `KERNEL_ENV` in this process's environment (inherited by every child: pool
    workers, Ray workers started here, the sandbox); True when pinned. A no-op when the CPU
    lacks AVX2."""
    if not cpu_has_avx2():
        return False
    os.environ.update(KERNEL_ENV)
    return True


def kernel_pins() -> dict[str, object]:
    """What holds in this process: each variable's value, and whether torch (if imported)
    runs the pinned ATen level."""
    out: dict[str, object] = {k: os.environ.get(k) for k in KERNEL_ENV}
    torch = sys.modules.get("torch")
    if torch is not None:
        out["torch_cpu_capability"] = torch.backends.cpu.get_cpu_capability()
        out["torch_threads"] = torch.get_num_threads()
    aten = KERNEL_ENV["ATEN_CPU_CAPABILITY"]
    env_held = all(os.environ.get(k) == v for k, v in KERNEL_ENV.items())
    out["held"] = env_held and (torch is None or str(out["torch_cpu_capability"]).lower() == aten)
    return out


@contextmanager
def deterministic(threads: int = 1) -> Iterator[None]:
    """Inside: torch with `threads` intra-op threads (a parallel sum's order depends on the
    count) and deterministic algorithms (an op without one raises rather than varies); both
    restored after. Every trainer of the project's networks runs inside one."""
    import torch

    before = (torch.get_num_threads(), torch.are_deterministic_algorithms_enabled())
    torch.set_num_threads(int(threads))
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.set_num_threads(before[0])
        torch.use_deterministic_algorithms(before[1])
