"""The wheel of a copy of the source tree, for the packaging tests (the tree is not written to)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("human_models", "reach_envs", "baselines", "leaderboard")


def build_wheel(tmp: Path) -> Path:
    """Copy the project's files below `tmp` and build its wheel there (``pip wheel --no-deps``,
    no build isolation); the wheel's path."""
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md", "LICENSE"):
        shutil.copy(ROOT / name, src / name)
    for pkg in PACKAGES:
        shutil.copytree(ROOT / pkg, src / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q"]
    subprocess.run([*cmd, "-w", str(tmp / "dist"), str(src)], check=True, timeout=600)
    (wheel,) = (tmp / "dist").glob("reach_envs-*.whl")
    return wheel
