"""Drawn layouts (`human_models.layouts.draw`): a scene's structure kept, its geometry new, the
robot able to work it, the env and the leaderboard's task data running on it."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import reach_envs  # noqa: F401 - registers the ids
from human_models.layouts import SCENES, get_layout, scene_rules
from human_models.layouts.draw import (
    DEFAULT_RANGES,
    PANDA_REACH_M,
    DrawRanges,
    draw_layout,
    robot_clearance_m,
    robot_reach_m,
)
from leaderboard.protocol.data import prepare_task, task_layout
from leaderboard.protocol.online import make_env
from leaderboard.protocol.suites import QUICK

NAMES = [s.layout for s in SCENES]


def _rng(seed: int) -> np.random.Generator:
    return np.random.default_rng([seed, 7])


@pytest.mark.parametrize("name", NAMES)
def test_a_draw_keeps_the_scene_and_is_a_function_of_the_generator(name: str) -> None:
    scene = get_layout(name)
    a, b, c = draw_layout(name, _rng(0)), draw_layout(name, _rng(0)), draw_layout(name, _rng(1))
    assert a.equals(b) and not a.equals(c)
    for drawn in (a, c):
        assert drawn.name == name + "_drawn" and drawn.kind == scene.kind
        assert scene_rules(drawn) == scene_rules(scene)
        with pytest.raises(ValueError, match="unknown layout"):
            get_layout(drawn.name)  # a drawn copy is never taken for its scene by name
        assert drawn.target_names == scene.target_names
        assert (drawn.sequences, drawn.procedure, drawn.free_start) == (
            scene.sequences,
            scene.procedure,
            scene.free_start,
        )
        assert drawn.starts.shape == scene.starts.shape
        assert drawn.env_id is None and drawn.meta["drawn_from"] == name
        assert not np.allclose(drawn.targets, scene.targets)


@pytest.mark.parametrize("name", NAMES)
def test_drawn_geometry_stays_in_its_ranges(name: str) -> None:
    """Independent of the draw's code path: every pairwise target distance changes by no more
    than the stretch range allows (plus the per-target jitter), heights move together by at
    most the table range, and the robot reaches every work place."""
    scene, r = get_layout(name), DEFAULT_RANGES
    iu = np.triu_indices(scene.n_targets, 1)
    d0 = np.linalg.norm(scene.targets[:, None, :2] - scene.targets[None, :, :2], axis=-1)[iu]
    slack = 6 * r.target_jitter_m  # two targets' moves, 3 SD each
    for seed in range(20):
        drawn = draw_layout(name, _rng(seed))
        d = np.linalg.norm(drawn.targets[:, None, :2] - drawn.targets[None, :, :2], axis=-1)[iu]
        assert np.all(d >= r.stretch[0] * d0 - slack) and np.all(d <= r.stretch[1] * d0 + slack)
        dz = drawn.targets[:, 2] - scene.targets[:, 2]
        assert np.allclose(dz, dz[0]) and abs(dz[0]) <= r.table_dz_m
        assert drawn.table_height_m - scene.table_height_m == pytest.approx(dz[0])
        assert robot_reach_m(drawn).max() <= max(PANDA_REACH_M, robot_reach_m(scene).max())
        assert robot_clearance_m(drawn) >= min(0.30, robot_clearance_m(scene))


def test_ranges_no_scene_can_fit_are_refused_with_the_fix() -> None:
    wide = DrawRanges(shift_m=100.0)
    with pytest.raises(ValueError, match="narrow the ranges"):
        draw_layout("handover", _rng(0), wide)
    for bad, match in (
        ({"turn_rad": -0.1}, "turn_rad must be a finite number >= 0"),
        ({"shift_m": float("nan")}, "shift_m must be a finite number >= 0"),
        ({"stretch": (1.2, 0.8)}, r"stretch must be \(low, high\) with 0 < low <= high"),
        ({"radius_scale": (0.0, 1.0)}, "radius_scale must be"),
    ):
        with pytest.raises(ValueError, match=match):
            DrawRanges(**bad)


@pytest.mark.parametrize("scene", SCENES, ids=lambda s: s.layout)
def test_the_env_runs_a_drawn_layout_and_the_oracle_works_it(scene) -> None:
    """The robot's IK reaches the drawn work places to 2 cm, and committing to the true target
    at once ends every episode correct, at most one in ten with a conflict (a drawn handover
    point can bring the gripper near the person's body)."""
    drawn = draw_layout(scene.layout, _rng(3))
    env = gym.make(scene.env_id, layout=drawn, max_episode_steps=None)
    try:
        u = env.unwrapped
        assert u.layout is drawn and u.goals.ik_error_m < 0.02
        conflicts = 0
        for ep in range(10):
            env.reset(seed=ep)
            done, info = False, {}
            while not done:
                _, _, term, trunc, info = env.step(u._true_target + 1)
                done = term or trunc
            assert info["correct"]
            conflicts += bool(info["conflict"])
        assert conflicts <= 1
    finally:
        env.close()


def test_a_task_that_draws_layouts_synthesizes_and_plays_on_the_seed_s_layout() -> None:
    task = dataclasses.replace(QUICK.task("grid_2x2"), draw_layouts=True, n_per_class=4)
    data = prepare_task(task, 0)
    assert data.test.layout.equals(task_layout(task, 0))
    assert not data.test.layout.equals(task_layout(task, 1))
    assert data.train.layout is data.test.layout is data.val.layout
    ends = np.array([tr.hand[-1] for tr in data.test_truth])
    nearest = np.argmin(
        np.linalg.norm(ends[:, None] - data.test.layout.targets[None], axis=-1), axis=1
    )
    assert np.mean(nearest == data.test_truth.targets) > 0.9  # reaches end at drawn targets
    env = make_env(task, data.test_truth, data.test)
    try:
        assert env.unwrapped.layout is data.test.layout
        assert env.spec.max_episode_steps >= env.unwrapped.step_bound
    finally:
        env.close()


def test_unset_task_fields_leave_the_suite_hashes_alone() -> None:
    """The recorded suite sets neither field: its hash is the one its committed records carry."""
    from leaderboard.protocol.suites import RECORDED

    assert RECORDED.content_hash() == "2097ffeb5ed72292"
    task = dataclasses.replace(QUICK.task("grid_2x2"), population=None, draw_layouts=False)
    assert "population" not in task.to_dict() and "draw_layouts" not in task.to_dict()
    set_ = QUICK.task("grid_2x2")
    assert set_.to_dict()["population"] == "recorded" and set_.to_dict()["draw_layouts"]
    with pytest.raises(ValueError, match="population"):
        dataclasses.replace(task, population="nobody")


def test_a_sealed_run_hides_the_drawn_layout_with_its_seeds() -> None:
    """On an official run the layout comes from the hidden synthesis seed: the public seed's
    draw (what a submission can compute) is not the one it is tested on."""
    from leaderboard.trust.seal import Seal, data_seeds

    seal = Seal.from_secret("5f1d0c7e9a3b4d2c8e6f0a1b" * 2)
    task = dataclasses.replace(QUICK.task("grid_2x2"), n_per_class=4)
    sealed = prepare_task(task, 0, seal)
    hidden, _ = data_seeds(0, seal)
    assert sealed.test.layout.equals(task_layout(task, hidden))
    assert not sealed.test.layout.equals(task_layout(task, 0))
