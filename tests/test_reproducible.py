"""Bit-reproducible scores: a learned predictor's quick cell, run twice in fresh processes, gives
the same record field by field (timings and dates aside), even when the second process is told
to pick torch's kernels as another CPU would (ATen's generic level, MKL's automatic branch,
oneDNN's SSE4.1): ``import baselines`` pins them (`baselines.determinism`). Without the pins
those choices change LTD-GCN's trained weights and so its scores."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from baselines.determinism import KERNEL_ENV, cpu_has_avx2
from leaderboard.protocol.results import without_timings

REACH_LEADERBOARD = str(Path(sys.executable).with_name("reach-leaderboard"))
#: what another machine's libraries would choose by themselves
OTHER_CPU = {"ATEN_CPU_CAPABILITY": "default", "MKL_CBWR": "AUTO", "ONEDNN_MAX_CPU_ISA": "SSE41"}

pytestmark = [
    pytest.mark.slow,  # ~40 s: two fresh processes, each training LTD-GCN on one task
    pytest.mark.skipif(not cpu_has_avx2(), reason="the kernel pins need an x86-64 CPU with AVX2"),
]


def _record(home: Path, extra_env: dict[str, str]) -> dict:
    """The stored record of ltd_gcn on the quick suite's hint_grid task (offline part), run in
    a fresh `reach-leaderboard` process with `extra_env`."""
    env = {**os.environ, **extra_env, "REACH_LEADERBOARD_HOME": str(home)}
    cmd = [
        REACH_LEADERBOARD,
        "run",
        "--suite",
        "quick",
        "--predictors",
        "ltd_gcn",
        "--tasks",
        "hint_grid",
        "--no-online",
        "--no-cache",
    ]
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    (path,) = (home / "results").glob("*.json")
    return json.loads(path.read_text())


def test_a_learned_cell_is_the_same_in_fresh_processes_whatever_the_cpu_would_pick(
    tmp_path: Path,
) -> None:
    first = _record(tmp_path / "a", {})
    second = _record(tmp_path / "b", OTHER_CPU)
    assert first["status"] == second["status"] == "ok"
    assert without_timings(first) == without_timings(second)
    for rec in (first, second):
        kernels = rec["environment"]["machine"]["kernels"]
        assert {k: kernels[k] for k in KERNEL_ENV} == KERNEL_ENV
        assert kernels["held"] is True
