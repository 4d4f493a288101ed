"""Every registered predictor follows the contract (docs/ARCHITECTURE.md, "Contracts"): built
from its ``"tiny"`` preset it fits, resets and updates on small data with valid beliefs on every
frame (dropouts included), round-trips through a checkpoint and refuses a layout mismatch; the
template methods check the state once; the registry imports lazily; the bounds: the oracle
scores 100 %, random scores chance.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import baselines
from baselines.base import Frame, Predictor, frames_of
from baselines.registry import BUILTINS, available, builtin_modules, get, make, registry
from human_models import get_layout
from human_models.synthesis import synthesize
from leaderboard.protocol.offline import evaluate_offline

NAMES = available()


@pytest.fixture(scope="module")
def data():
    """Small synthesized data with skeletons (forecasters need joints), 30 Hz to stay fast."""
    ds = synthesize("grid_2x2", n_per_class=5, subjects=2, seed=7, rate_hz=30.0)
    return ds.split("random", n_train_per_class=3, seed=0)


def _nan(a):
    """`a` all NaN (None stays None)."""
    return None if a is None else np.full_like(a, np.nan)


def _dropout(f: Frame) -> Frame:
    """A sensor dropout: every observed quantity NaN."""
    return Frame(
        t=f.t, hand=np.full(3, np.nan), joints=_nan(f.joints), arm_angles=_nan(f.arm_angles)
    )


def _start_reach(p: Predictor, layout, traj) -> None:
    p.reset(layout, start=traj.start)
    if p.uses_label:
        p.set_label(traj.target)


def test_registry_has_the_classical_predictors() -> None:
    for name in ("pft", "gmm", "constant_velocity", "nearest_direction", "random", "oracle"):
        assert name in NAMES


def test_every_builtin_registers_its_name_with_a_tiny_preset() -> None:
    assert set(BUILTINS) <= set(NAMES)
    assert builtin_modules() == tuple(dict.fromkeys(BUILTINS.values()))
    for name, cls in registry().items():
        assert cls.name == name and get(name) is cls
        assert isinstance(cls.preset("tiny"), dict)
        assert cls.preset("default") == {}
    with pytest.raises(ValueError, match="available"):
        get("no_such_predictor")
    with pytest.raises(ValueError, match="presets: \\['default', 'tiny'"):
        get("pft").preset("huge")


def test_import_baselines_loads_no_predictor_module_and_no_torch() -> None:
    code = (
        "import sys, baselines; "
        "assert 'torch' not in sys.modules and 'baselines.pft' not in sys.modules; "
        "baselines.available(); assert 'baselines.pft' not in sys.modules; "
        "p = baselines.make('pft'); assert 'torch' not in sys.modules; print(p.name)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "pft"
    assert baselines.make is make and baselines.registry is registry


@pytest.mark.parametrize("name", NAMES)
def test_contract(name: str, data, tmp_path) -> None:
    train, test = data
    p = make(name, preset="tiny")
    assert p.fit(train) is p and p.is_fitted
    res = evaluate_offline(p, test)  # validates every belief
    assert res.n_reaches == len(test)
    # dropouts: a NaN frame gives a valid belief
    traj = test[0]
    _start_reach(p, test.layout, traj)
    frames = frames_of(traj)
    for i, f in enumerate(frames):
        b = p.update(_dropout(f) if i == 3 else f)
        b.validate(test.layout.n_targets)
    # checkpoint round trip gives the same beliefs; the loaded predictor is fitted
    q = type(p).load(p.save(tmp_path / name))
    assert q.is_fitted
    for pred in (p, q):
        _start_reach(pred, test.layout, traj)
    for f in frames[:15]:
        assert np.allclose(p.update(f).probs, q.update(f).probs, atol=1e-6)
    # unknown options and a layout mismatch are errors
    with pytest.raises(ValueError):
        make(name, no_such_option=1)
    with pytest.raises(ValueError, match="layout"):
        p.reset(get_layout("hint_grid"))


@pytest.mark.parametrize("name", NAMES)
def test_state_is_checked_before_the_hooks_run(name: str, data) -> None:
    train, test = data
    frame = frames_of(test[0])[0]
    p = make(name, preset="tiny")
    with pytest.raises(RuntimeError, match=r"call reset\(layout\) before update\(\)"):
        p.update(frame)
    if p.requires_fit:
        with pytest.raises(RuntimeError, match=r"call fit\(dataset\) or load\(path\) first"):
            p.reset(test.layout)
    with pytest.raises(TypeError, match="ReachDataset"):
        p.fit(list(train))


@pytest.mark.parametrize("name", NAMES)
def test_the_label_reaches_upper_bounds_only(name: str, data) -> None:
    train, test = data
    p = make(name, preset="tiny")
    if not p.uses_label:
        with pytest.raises(TypeError, match="uses_label is False"):
            p.set_label(0)
        return
    if p.requires_fit:
        p.fit(train)
    p.reset(test.layout)
    with pytest.raises(RuntimeError, match=r"set_label\(target\)"):
        p.update(frames_of(test[0])[0])
    p.set_label(1)
    assert p.label == 1 and p.update(frames_of(test[0])[0]).top == 1
    p.reset(test.layout)  # the label does not leak into the next reach
    assert p.label is None


def test_oracle_scores_100_and_random_scores_chance(data) -> None:
    train, test = data
    o = evaluate_offline(make("oracle", preset="tiny").fit(train), test)
    assert o.m1 == 100.0 and o.m2 == 100.0 and np.all(o.curve_time == 1.0)
    r = evaluate_offline(make("random", preset="tiny").fit(train), test)
    assert r.m2 == pytest.approx(100.0 / 4) and r.nll.mean() == pytest.approx(np.log(4))


@pytest.mark.parametrize("name", NAMES)
def test_a_training_reach_its_sensor_never_saw_is_left_out(name: str, data) -> None:
    """A reach lost whole to a tracker dropout (every observed value NaN) is no demonstration:
    every built-in fits without it, to the same model as on the data without that reach."""
    from human_models.data import ReachDataset

    train, test = data
    first = train[0]
    lost = first.replace(
        hand=_nan(first.hand), joints=_nan(first.joints), arm_angles=_nan(first.arm_angles)
    )
    with_lost = ReachDataset([lost, *list(train)[1:]], train.layout)
    without = ReachDataset(list(train)[1:], train.layout)
    a = make(name, preset="tiny").fit(with_lost)
    b = make(name, preset="tiny").fit(without)
    for pred in (a, b):
        _start_reach(pred, test.layout, test[0])
    for f in frames_of(test[0]):
        np.testing.assert_array_equal(a.update(f).probs, b.update(f).probs)
