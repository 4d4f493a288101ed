"""The Ray backend on a real two-node cluster: ``ray start --head`` plus a second node joined with
``ray start --address`` (its own CPU and a resource of its own), torn down after. A small suite
run on it with ``backend="ray", address=...`` gives the local pool's records for the same cells
(only the timings differ)."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

from leaderboard.execution.cells import CellCache  # noqa: E402
from leaderboard.execution.entries import builtin_entries  # noqa: E402
from leaderboard.execution.runner import run_suite  # noqa: E402

sys.path.insert(0, str(Path(__file__).parent))
from _procs import live  # noqa: E402
from test_cells import KEY, PREDICTORS, scores, two_seed_suite  # noqa: E402

RAY = str(Path(sys.executable).with_name("ray"))
pytestmark = pytest.mark.slow  # ~30 s on the shared 2 cores: two node starts, 8 cells


def _free_ports(n: int) -> list[int]:
    """`n` distinct ports free on this machine right now."""
    socks, ports = [], []
    for _ in range(n):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
        ports.append(s.getsockname()[1])
    for s in socks:
        s.close()
    return ports


def _node_args(ports: list[int]) -> list[str]:
    """Every port a node opens, from `ports` (none of Ray's fixed defaults: a second node on
    this machine, or another cluster, must not collide)."""
    names = (
        "--node-manager-port",
        "--object-manager-port",
        "--dashboard-agent-grpc-port",
        "--dashboard-agent-listen-port",
        "--metrics-export-port",
        "--runtime-env-agent-port",
    )
    args = [f"{n}={p}" for n, p in zip(names, ports, strict=False)]
    return [*args, "--worker-port-list=" + ",".join(map(str, ports[len(names) :]))]


def _descendants(roots: set[int]) -> set[int]:
    """`roots` and every process below them (Linux ``/proc``)."""
    parent = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError, IndexError):
                parent[int(d.name)] = int((d / "stat").read_text().rsplit(")", 1)[1].split()[1])
    out, grew = set(roots), True
    while grew:
        more = {p for p, pp in parent.items() if pp in out and p not in out}
        out |= more
        grew = bool(more)
    return out


def _cluster_pids(temp_dir: str) -> set[int]:
    """The processes of the cluster whose root temporary folder is `temp_dir`, with their
    children (workers and agents rename themselves, so they are found as children)."""
    roots = set()
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            with contextlib.suppress(OSError):
                if temp_dir.encode() in (d / "cmdline").read_bytes():
                    roots.add(int(d.name))
    return live(_descendants(roots) - {os.getpid()})  # zombies are gone already


def _teardown(temp_dir: str) -> None:
    """Stop this cluster's processes only (``ray stop`` would stop every Ray instance of the
    machine, e.g. another job's)."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in _cluster_pids(temp_dir):
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.monotonic() + 10
        while _cluster_pids(temp_dir) and time.monotonic() < deadline:
            time.sleep(0.2)


def _auth_env(private: Path) -> dict[str, str]:
    """This process's environment with a new cluster token: ``ray get-auth-token --generate``
    writes it below a private home (never the user's ``~/.ray``), and ``RAY_AUTH_TOKEN_PATH``
    names it for every node and driver. Token authentication stays on (Ray's default)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env["RAY_USAGE_STATS_ENABLED"] = "0"
    done = subprocess.run(
        [RAY, "get-auth-token", "--generate"],
        env={**env, "HOME": str(private)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    token = private / ".ray" / "auth_token"
    assert token.stat().st_mode & 0o077 == 0, oct(token.stat().st_mode)  # private to its user
    assert done.stdout.strip() == token.read_text().strip()
    return {**env, "RAY_AUTH_TOKEN_PATH": str(token)}


@pytest.fixture(scope="module")
def cluster() -> Iterator[str]:
    """A head (1 CPU) and a worker node (1 CPU, resource ``second_node``) with token
    authentication on, both given the same generated token; its address. The test process
    joins with that token too (``RAY_AUTH_TOKEN_PATH`` set while the module runs)."""
    temp_dir = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # short: sockets live below it
    port, client, dash, *rest = _free_ports(3 + 2 * 16)
    address = f"127.0.0.1:{port}"
    env = _auth_env(Path(tempfile.mkdtemp(prefix="rtok")))
    saved = os.environ.get("RAY_AUTH_TOKEN_PATH")
    os.environ["RAY_AUTH_TOKEN_PATH"] = env["RAY_AUTH_TOKEN_PATH"]
    common = ["--disable-usage-stats", "--num-cpus=1"]
    head = [
        RAY,
        "start",
        "--head",
        f"--port={port}",
        "--node-ip-address=127.0.0.1",
        f"--ray-client-server-port={client}",
        f"--dashboard-port={dash}",
        f"--temp-dir={temp_dir}",
        "--include-dashboard=false",
        *common,
        *_node_args(rest[:16]),
    ]
    worker = [
        RAY,
        "start",
        f"--address={address}",
        "--node-ip-address=127.0.0.1",
        '--resources={"second_node": 1}',
        *common,
        *_node_args(rest[16:]),
    ]
    try:
        for cmd in (head, worker):
            done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120)
            assert done.returncode == 0, f"{' '.join(cmd)}:\n{done.stdout}\n{done.stderr}"
        ray.init(address=address, log_to_driver=False)
        try:
            nodes = [n for n in ray.nodes() if n["Alive"]]
            assert len(nodes) == 2, nodes
            assert ray.cluster_resources().get("CPU") == 2.0
            assert ray.cluster_resources().get("second_node") == 1.0
        finally:
            ray.shutdown()
        yield address
    finally:
        _teardown(temp_dir)
        shutil.rmtree(temp_dir, ignore_errors=True)
        shutil.rmtree(Path(env["RAY_AUTH_TOKEN_PATH"]).parents[1], ignore_errors=True)
        if saved is None:
            os.environ.pop("RAY_AUTH_TOKEN_PATH", None)
        else:
            os.environ["RAY_AUTH_TOKEN_PATH"] = saved


def test_a_two_node_cluster_gives_the_local_pools_records(cluster: str, tmp_path: Path) -> None:
    """The same 4 cells on the cluster and in a local pool of 2: equal records but for the
    timings; the Ray run fills its own cell cache with every cell."""
    local = run_suite(builtin_entries(PREDICTORS), two_seed_suite(), progress=False, workers=2)
    cache = CellCache(tmp_path / "cells", key=KEY)
    on_ray = run_suite(
        builtin_entries(PREDICTORS),
        two_seed_suite(),
        progress=False,
        backend="ray",
        address=cluster,
        cache=cache,
    )
    assert [r["status"] for r in on_ray] == ["ok", "ok"], [r["failures"] for r in on_ray]
    assert len(cache.writes) == 4
    assert scores(on_ray) == scores(local)
    assert not ray.is_initialized()  # the driver left the cluster; the cluster runs on


def test_a_driver_without_the_token_is_refused_with_the_fix(cluster: str, tmp_path: Path) -> None:
    """Authentication is on: a driver with no token (an empty home, no ``RAY_AUTH_TOKEN_PATH``)
    cannot join, and the leaderboard's ``--address`` path says where the token goes (no
    traceback)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")}
    env["HOME"] = str(tmp_path)
    cmd = [
        str(Path(sys.executable).with_name("reach-leaderboard")),
        "run",
        "--suite",
        "quick",
        "--predictors",
        "random",
        "--tasks",
        "sort_bins",
        "--backend",
        "ray",
        "--address",
        cluster,
        "--no-cache",
    ]
    env["REACH_LEADERBOARD_HOME"] = str(tmp_path / "board")
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=180)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "RAY_AUTH_TOKEN_PATH" in done.stderr and "Traceback" not in done.stderr, done.stderr
    assert not (tmp_path / "board" / "results").exists() or not any(
        (tmp_path / "board" / "results").iterdir()
    )
