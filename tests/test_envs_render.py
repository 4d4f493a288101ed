"""The render tools write a GIF of an episode and one PNG per scene."""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from reach_envs.render import render_episode, write_scene_frames


def test_render_episode_writes_an_animated_gif(tmp_path):
    out = render_episode(
        "ReachEnvs/Handover-v0", tmp_path / "ep.gif", policy="oracle", size=(96, 72)
    )
    with Image.open(out) as im:
        assert im.n_frames > 3
        assert im.size == (96, 72)
        im.seek(0)
        first = np.asarray(im.convert("RGB")).copy()
        im.seek(im.n_frames - 1)
        last = np.asarray(im.convert("RGB"))
    assert not np.array_equal(first, last)  # something moved


def test_render_arguments_are_validated(tmp_path):
    with pytest.raises(ValueError, match="Handover"):
        render_episode("ReachEnvs/Kitchen-v0", tmp_path / "x.gif")
    with pytest.raises(ValueError, match="oracle"):
        render_episode("ReachEnvs/Handover-v0", tmp_path / "x.gif", policy="smart")


def test_scene_frames_one_png_per_layout(tmp_path):
    paths = write_scene_frames(tmp_path, size=(64, 48))
    assert sorted(p.stem for p in paths) == sorted(
        ["sort_bins", "grid_2x2", "grid_3x3", "hint_grid", "handover", "assembly"]
    )
    for p in paths:
        with Image.open(p) as im:
            assert im.size == (64, 48)
