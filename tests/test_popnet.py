"""PopNet (`baselines.popnet`): the contract on any K, exact checkpoints, invariance to moving
the scene and the person together, the task prior, the filter, the temperature, the streamed
inputs equal the training inputs, the shipped network finds the target of a straight reach, its
domain randomization (drawn layouts, people around the recorded population, seeds clear of the
suites') and what it discloses of its pretraining.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from baselines.base import Frame, frames_of
from baselines.popnet import HandFilter, PopNet, PopNetConfig, shipped_path
from baselines.popnet.randomize import (
    PRETRAIN_RANGES,
    PRETRAIN_SEED,
    SPEED_MEAN_SHIFT,
    SPREAD_RANGE,
    population_sets,
    set_recipe,
)
from baselines.popnet.training import all_frame_logits, fit_temperature
from baselines.registry import make
from human_models import LAYOUTS, ReachDataset, ReachTrajectory, minimum_jerk
from human_models.body.vectors import rot_z
from human_models.layouts.draw import DEFAULT_RANGES
from human_models.population import RECORDED_POPULATION, Population
from human_models.synthesis import synthesize
from leaderboard.protocol.offline import evaluate_offline

TINY = {"hidden": 8, "scorer_sizes": (8,), "batch_size": 8, "frames_per_reach": 4}


@pytest.fixture(scope="module")
def data() -> tuple[ReachDataset, ReachDataset]:
    ds = synthesize("grid_3x3", n_per_class=3, subjects=2, seed=11, sensor="kinect30")
    return ds.split("random", test_fraction=0.3, seed=0)


@pytest.fixture(scope="module")
def scene_free() -> PopNet:
    """A tiny network pretrained on two small sets (not tied to a layout)."""
    return PopNet.pretrain(steps=3, pretrain_sets=2, pretrain_reaches=12, **TINY)


def _stream(pred: PopNet, layout, traj: ReachTrajectory, prior=None) -> np.ndarray:
    pred.reset(layout, prior=prior)
    return np.stack([pred.update(f).probs for f in frames_of(traj)])


def test_scratch_fits_and_gives_valid_beliefs_with_dropouts(data) -> None:
    train, test = data
    pred = make("popnet", preset="scratch").fit(train)
    res = evaluate_offline(pred, test)  # validates every belief
    assert res.n_reaches == len(test)
    frames = frames_of(test[0])
    pred.reset(test.layout)
    nan = Frame(t=frames[2].t, hand=np.full(3, np.nan))
    for f in [frames[0], nan, *frames[1:]]:
        pred.update(f).validate(test.layout.n_targets)


def test_checkpoint_round_trip_gives_the_exact_beliefs(data, tmp_path) -> None:
    train, test = data
    pred = make("popnet", preset="scratch", seed=3).fit(train)
    back = PopNet.load(pred.save(tmp_path / "p.npz"))
    assert back.temperature == pred.temperature and back.config == pred.config
    for traj in list(test)[:3]:
        assert np.array_equal(_stream(pred, test.layout, traj), _stream(back, test.layout, traj))


@pytest.mark.parametrize("name", list(LAYOUTS))
def test_one_network_serves_every_layout(scene_free: PopNet, name: str) -> None:
    ds = synthesize(name, n_per_class=1, subjects=1, seed=5, sensor="depthcam30")
    probs = _stream(scene_free, ds.layout, ds[0])
    assert probs.shape == (len(ds[0]), ds.layout.n_targets)
    assert np.allclose(probs.sum(axis=1), 1.0) and np.all(np.isfinite(probs))


def test_translating_and_turning_scene_and_person_together_changes_nothing(scene_free) -> None:
    ds = synthesize("sort_bins", n_per_class=1, subjects=1, seed=2, sensor="kinect30")
    rot, shift = rot_z(0.7), np.array([3.0, -1.5, 0.25])
    layout = ds.layout
    moved = dataclasses.replace(layout, targets=layout.targets @ rot.T + shift)
    for traj in list(ds)[:3]:
        hand = np.where(np.isfinite(traj.hand), traj.hand @ rot.T + shift, np.nan)
        a = _stream(scene_free, layout, traj)
        b = _stream(scene_free, moved, traj.replace(hand=hand))
        assert np.allclose(a, b, atol=1e-5)
        shifted_only = dataclasses.replace(layout, targets=layout.targets + shift)
        c = _stream(scene_free, shifted_only, traj)
        assert not np.allclose(a, c, atol=1e-3)  # the person must move with the scene


def test_the_prior_multiplies_the_belief(scene_free) -> None:
    ds = synthesize("grid_2x2", n_per_class=1, subjects=1, seed=3)
    prior = np.array([0.1, 0.2, 0.3, 0.4])
    plain = _stream(scene_free, ds.layout, ds[0])
    with_prior = _stream(scene_free, ds.layout, ds[0], prior=prior)
    expected = plain * prior / (plain * prior).sum(axis=1, keepdims=True)
    assert np.allclose(with_prior, expected, atol=1e-9)
    scene_free.reset(ds.layout, prior=prior)
    nan = Frame(t=0.0, hand=np.full(3, np.nan))
    assert np.allclose(scene_free.update(nan).probs, prior)


def test_streamed_inputs_equal_the_training_inputs(data) -> None:
    train, test = data
    pred = make("popnet", weights="train", steps=2, **TINY).fit(train)
    pred.temperature = 1.0
    batched = all_frame_logits(pred.net, pred.examples(test[:4]))
    for (logits, _), traj in zip(batched, test[:4], strict=True):
        probs = _stream(pred, test.layout, traj)
        first = int(np.argmax(np.all(np.isfinite(traj.hand), axis=1)))
        ref = torch.softmax(torch.from_numpy(logits), dim=1).numpy()
        assert np.allclose(probs[first:], ref, atol=1e-5)


def test_kalman_filter_predicts_through_dropouts_and_skips_outliers() -> None:
    f = HandFilter("kalman", noise_m=0.001, accel_psd=1.0)
    v = np.array([0.5, -0.2, 0.1])
    for i in range(60):
        st = f.step(i / 60, v * i / 60)
    assert np.allclose(st.vel, v, atol=1e-3)
    before = st.pos.copy()
    gap = f.step(61 / 60, np.full(3, np.nan))  # dropout: pure prediction over 2 frames
    assert np.allclose(gap.pos, before + 2 / 60 * st.vel)
    spike = f.step(62 / 60, v * 62 / 60 + 0.5)  # a 0.5 m outlier is skipped
    assert np.allclose(spike.pos, v * 62 / 60, atol=2e-3)
    raw = HandFilter("raw")
    raw.step(0.0, np.zeros(3))
    assert np.allclose(raw.step(0.5, np.array([0.1, 0, 0])).vel, [0.2, 0, 0])


def test_temperature_recovers_the_true_one() -> None:
    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 2.0, size=(20000, 5))
    p = np.exp(z - z.max(1, keepdims=True))
    p /= p.sum(1, keepdims=True)
    y = (p.cumsum(1) > rng.uniform(size=(len(p), 1))).argmax(1)
    rows = [(2.5 * z[i : i + 1], int(y[i])) for i in range(len(z))]
    assert fit_temperature(rows) == pytest.approx(2.5, rel=0.05)


def test_bad_options_name_the_fix() -> None:
    with pytest.raises(ValueError, match="weights='train'"):
        PopNetConfig(hidden=8)
    with pytest.raises(ValueError, match="unknown filter"):
        PopNetConfig(weights="train", filter="median")
    with pytest.raises(ValueError, match="tokens"):
        PopNet.pretrain(head="fixed", n_fixed=4, pretrain_sets=1)


@pytest.mark.skipif(not shipped_path().is_file(), reason="the shipped checkpoint is not built")
def test_the_shipped_network_finds_the_target_of_a_straight_reach() -> None:
    pred = PopNet.load(shipped_path())
    layout = LAYOUTS["grid_3x3"]
    p0 = layout.starts[0]
    s = np.linspace(0.0, 1.0, 37)
    for k, target in enumerate(layout.targets):
        hand = minimum_jerk(p0, target, s)
        traj = ReachTrajectory(t=1.2 * s, hand=hand, target=k, layout=layout.name)
        probs = _stream(pred, layout, traj)
        assert probs[-1].argmax() == k and probs[-1, k] > 0.5


def test_the_frame_rate_does_not_change_the_clock(scene_free) -> None:
    layout = LAYOUTS["grid_2x2"]
    p0, target = layout.starts[0], layout.targets[2]
    encs, finals = [], []
    for rate in (30.0, 120.0):
        t = np.arange(round(1.2 * rate) + 1) / rate
        hand = minimum_jerk(p0, target, t / t[-1])
        probs = _stream(scene_free, layout, ReachTrajectory(t=t, hand=hand, target=2))
        encs.append(scene_free._enc.n_ticks)
        finals.append(probs[-1])
    assert encs[0] == encs[1] == 37  # ticks at 0, 1/30, ..., 1.2 s
    assert np.allclose(finals[0], finals[1], atol=0.05)


def test_train_predictor_all_layouts_writes_a_scene_free_checkpoint(tmp_path) -> None:
    from leaderboard.cli.envs import main

    opts = ["pretrain_sets=2", "pretrain_reaches=10", "steps=2", "hidden=8", "scorer_sizes=[8]"]
    argv = ["train-predictor", "popnet", "--layout", "all", "--out", str(tmp_path)]
    assert main(argv + [a for o in opts for a in ("--set", o)]) == 0
    pred = PopNet.load(tmp_path / "popnet_default.npz")
    assert pred.fitted_layout is None and pred.config.hidden == 8
    assert pred.train_meta["first_seed"] >= 1_000_000


def _around_recorded(pop: Population) -> bool:
    """`pop` is the recorded preset but for its spread scale and mean log speed (in range)."""
    rec = RECORDED_POPULATION
    same = dataclasses.replace(pop, spread=rec.spread, log_speed_mean=rec.log_speed_mean)
    scale = pop.spread / rec.spread
    shift = abs(pop.log_speed_mean - rec.log_speed_mean)
    return same == rec and SPREAD_RANGE[0] <= scale <= SPREAD_RANGE[1] and shift <= SPEED_MEAN_SHIFT


def test_the_sets_are_drawn_layouts_with_people_around_the_recorded_population() -> None:
    names = list(LAYOUTS)
    recipes = [set_recipe(i) for i in range(5 * len(names))]
    for i, r in enumerate(recipes):
        scene = LAYOUTS[names[i % len(names)]]
        assert r.seed == PRETRAIN_SEED + i and _around_recorded(r.population)
        if i < len(names):  # the first copy of each scene as built
            assert r.layout is scene
        else:  # a drawn copy (`draw_layout`), never the scene as built
            assert r.layout.meta.get("drawn_from") == scene.name and not r.layout.equals(scene)
    spreads = [r.population.spread / RECORDED_POPULATION.spread for r in recipes]
    assert min(spreads) < 0.8 and max(spreads) > 1.6  # the range is used, not one value
    scenes = [LAYOUTS[r.layout.meta.get("drawn_from", r.layout.name)] for r in recipes]
    assert any(r.layout.n_targets < s.n_targets for r, s in zip(recipes, scenes, strict=True))
    d, w = DEFAULT_RANGES, PRETRAIN_RANGES  # the pretraining draws cover the suites' draws
    assert w.turn_rad >= d.turn_rad and w.shift_m >= d.shift_m and w.table_dz_m >= d.table_dz_m
    assert w.stretch[0] <= d.stretch[0] and w.stretch[1] >= d.stretch[1]
    assert w.radius_scale[0] <= d.radius_scale[0] and w.radius_scale[1] >= d.radius_scale[1]
    assert w.target_jitter_m >= d.target_jitter_m


def test_a_synthesized_set_has_the_recipes_layout_people_and_seed() -> None:
    ds = list(population_sets(2, layouts=["grid_2x2"], reaches_per_set=4, subjects=2))[1]
    r = set_recipe(1, layouts=["grid_2x2"])
    assert ds.layout.equals(r.layout) and ds.layout.meta.get("drawn_from") == "grid_2x2"
    assert ds.meta["population"] == r.population.to_dict() and ds.meta["seed"] == r.seed


def test_pretraining_seeds_stay_clear_of_the_suites_seeds(scene_free) -> None:
    for seed in (0, 1, 2, PRETRAIN_SEED - 1):
        with pytest.raises(ValueError, match="pretraining seeds start"):
            set_recipe(0, seed=seed)
    meta = scene_free.train_meta
    assert meta["first_seed"] >= PRETRAIN_SEED and meta["calibration_first_seed"] > PRETRAIN_SEED


def test_pretraining_is_disclosed_from_the_checkpoint_and_none_when_trained_on_the_task(
    scene_free, tmp_path
) -> None:
    info = scene_free.pretraining()
    assert info is not None and info.sets == 2 and info.layouts == tuple(LAYOUTS)
    assert info.reaches == scene_free.train_meta["reaches"] > 0 and info.drawn_layouts
    assert "recorded" in info.populations[0] and info.seeds == (PRETRAIN_SEED, PRETRAIN_SEED + 1)
    assert PopNet.load(scene_free.save(tmp_path / "p.npz")).pretraining() == info
    assert make("popnet", preset="scratch").pretraining() is None
    assert make("constant_velocity").pretraining() is None


@pytest.mark.skipif(not shipped_path().is_file(), reason="the shipped checkpoint is not built")
def test_the_shipped_network_discloses_drawn_layouts_and_recorded_people() -> None:
    info = make("popnet").pretraining()  # before fit: read from the shipped file's header
    assert info is not None and info.reaches > 10_000 and info.layouts == tuple(LAYOUTS)
    assert info.drawn_layouts and all("recorded" in p for p in info.populations)
    assert info.seeds[0] >= PRETRAIN_SEED
