"""The command-line programs: `reach-envs` and what both commands share (`reach-leaderboard`'s
commands are tested in test_leaderboard.py, `reach-envs train`/`evaluate` in test_rl.py)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import human_models as hm
from leaderboard.cli.envs import main

#: Modules building a parser must not import.
HEAVY = (
    "torch",
    "pybullet",
    "stable_baselines3",
    "gymnasium",
    "leaderboard.execution.runner",
    "human_models",
)


def test_building_the_parsers_imports_nothing_heavy() -> None:
    """``--help`` stays fast: the parsers are built without torch, PyBullet, SB3, Gymnasium,
    the leaderboard runner or the human models (each command imports them when it runs)."""
    code = (
        "import sys\n"
        "from leaderboard.cli import board, envs\n"
        "envs.build_parser(); board.build_parser()\n"
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_version_and_python_m_leaderboard(capsys) -> None:
    from importlib.metadata import version

    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out.strip() == f"reach-envs {version('reach-envs')}"
    out = subprocess.run(
        [sys.executable, "-m", "leaderboard", "--help"], capture_output=True, text=True, check=True
    )
    assert out.stdout.startswith("usage: reach-leaderboard")


def test_help_shows_defaults_and_choices(capsys) -> None:
    from leaderboard.cli.board import main as board

    with pytest.raises(SystemExit):
        board(["run", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "one of quick, standard, recorded; default: quick" in text
    with pytest.raises(SystemExit):
        board(["run", "--workers", "0"])
    assert "must be >= 1" in capsys.readouterr().err


def test_synth_figure_writes_a_png(tmp_path, capsys):
    out = tmp_path / "layouts.png"
    assert main(["synth-figure", "--out", str(out), "--n-per-class", "2"]) == 0
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    printed = capsys.readouterr().out
    for name in hm.LAYOUT_NAMES:
        assert name in printed


def test_synth_writes_a_loadable_dataset(tmp_path):
    out = tmp_path / "ho.npz"
    assert main(["synth", "--layout", "handover", "--n-per-class", "3", "--out", str(out)]) == 0
    ds = hm.ReachDataset.load(out)
    assert len(ds) == 12 and np.all(ds.targets < 4)


def test_bad_layout_is_a_clear_error(tmp_path, capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["synth", "--layout", "nope", "--out", str(tmp_path / "x.npz")])
    assert exit_.value.code == 2
    assert "invalid choice: 'nope' (choose from 'sort_bins'" in capsys.readouterr().err


def test_train_predictor_writes_a_checkpoint_that_loads(tmp_path):
    import json

    import baselines
    from baselines.io import CheckpointError, load_predictor

    out = tmp_path / "pft"
    argv = ["train-predictor", "pft", "--layout", "grid_2x2", "--out", str(out)]
    assert main([*argv, "--n-per-class", "4", "--sensor", "vicon120"]) == 0
    record = json.loads((out / "train.json").read_text())
    assert record["predictor"] == "pft" and record["layout"] == "grid_2x2"
    pred = load_predictor(out / "predictor.npz", layout=hm.get_layout("grid_2x2"))
    assert isinstance(pred, baselines.registry()["pft"])
    with pytest.raises(CheckpointError, match="grid_2x2"):
        load_predictor(out / "predictor.npz", layout=hm.get_layout("sort_bins"))
    (tmp_path / "broken.npz").write_bytes(b"\x00garbage")
    with pytest.raises(CheckpointError, match="broken"):
        load_predictor(tmp_path / "broken.npz")


def test_train_predictor_rejects_unknown_names_and_options(tmp_path, capsys):
    out = str(tmp_path / "x")
    assert main(["train-predictor", "nope", "--layout", "grid_2x2", "--out", out]) == 2
    assert "available" in capsys.readouterr().err
    argv = ["train-predictor", "pft", "--layout", "grid_2x2", "--out", out, "--set", "bogus=1"]
    assert main(argv) == 2
    assert "allowed" in capsys.readouterr().err
    assert (
        main(["train-predictor", "pft", "--layout", "grid_2x2", "--out", out, "--epochs", "3"]) == 2
    )
    assert "epochs" in capsys.readouterr().err
