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
