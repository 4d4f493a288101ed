"""``pip install <wheel>`` outside the repository: the wheel built from a copy of the tree
installs into a fresh venv, imports from there (not from the source tree) and runs both
commands from a folder that is not the repository, with the package data it ships."""

from __future__ import annotations

import os
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest
from _wheel import build_wheel


def _fresh_venv(tmp: Path) -> Path:
    """A new venv whose only reach-envs is the wheel's; the dependencies come from this
    interpreter's site-packages as a plain path (a ``.pth`` line: its own ``.pth`` files, the
    editable install of the source tree among them, are not run)."""
    venv = tmp / "venv"
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(venv)], check=True)
    py = venv / "bin" / "python"
    ask = [str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"]
    purelib = subprocess.run(ask, check=True, capture_output=True, text=True).stdout.strip()
    (Path(purelib) / "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    return py


@pytest.mark.slow
def test_the_wheel_installs_and_runs_outside_the_repository(tmp_path: Path) -> None:
    wheel = build_wheel(tmp_path)
    meta = next(n for n in zipfile.ZipFile(wheel).namelist() if n.endswith("dist-info/METADATA"))
    metadata = zipfile.ZipFile(wheel).read(meta).decode()
    assert "Classifier: Typing :: Typed" in metadata
    py = _fresh_venv(tmp_path)
    pip = [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q"]
    subprocess.run([*pip, str(wheel)], check=True, timeout=300)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    code = (
        "import reach_envs, leaderboard, baselines, human_models\n"
        "from reach_envs.hyperparams import hyperparams_path\n"
        "print(reach_envs.__file__)\n"
        "print(hyperparams_path('ppo').is_file())\n"
    )
    run = subprocess.run(
        [str(py), "-c", code], cwd=outside, env=env, capture_output=True, text=True, check=True
    )
    where, shipped = run.stdout.split()
    assert Path(where).is_relative_to(tmp_path / "venv") and shipped == "True"
    for command in ("reach-envs", "reach-leaderboard"):
        script = py.parent / command
        done = subprocess.run(
            [str(script), "--help"], cwd=outside, env=env, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr
        assert done.stdout.startswith(f"usage: {command}")
