"""The `reach-envs` command."""

from __future__ import annotations

import numpy as np

import human_models as hm
from leaderboard.cli import main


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
    assert main(["synth", "--layout", "nope", "--out", str(tmp_path / "x.npz")]) == 2
    assert "expected one of" in capsys.readouterr().err


def test_train_predictor_writes_a_checkpoint_that_loads(tmp_path):
    import json

    import pytest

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
