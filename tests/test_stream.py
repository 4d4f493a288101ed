"""A sandbox's stream returns what it recorded, whatever the path its messages take.

A built-in streams one reach per message, a submission frame by frame; both return a `Stream`
whose beliefs are exactly those of the same predictor called frame by frame (in the sandbox or
in this process), with one parent-timed latency per frame. The episodes' `ReplayOrLive` serves
those beliefs while the frames match and the live predictor's answers after.
"""

from __future__ import annotations

import ast
import dataclasses
import importlib.util
from pathlib import Path

import numpy as np
import pytest

from baselines.base import frames_of
from human_models.layouts import get_layout
from human_models.synthesis import synthesize
from leaderboard.protocol.online import ReplayOrLive
from leaderboard.trust.sandbox import FactorySpec, Limits, SandboxedPredictor

ROOT = Path(__file__).resolve().parents[1]
GOOD = f"{ROOT}/tests/fixtures/bad_predictors.py:good"


@pytest.fixture(scope="module")
def split():
    lay = get_layout("sort_bins")
    ds = synthesize(lay, n_per_class=3, subjects=2, seed=3)
    return ds.split("random", n_train_per_class=2, seed=0)


def _frame_by_frame(pred, test) -> list[np.ndarray]:
    out = []
    for tr in test:
        pred.reset(test.layout, start=tr.start if tr.start >= 0 else None)
        if getattr(pred, "uses_label", False):
            pred.set_label(int(tr.target))
        out.append(np.array([pred.update(f).probs for f in frames_of(tr)]))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["pft", "oracle"])
def test_a_builtin_stream_equals_its_frame_by_frame_calls(split, name: str) -> None:
    train, test = split
    spec = FactorySpec.builtin(name)
    with SandboxedPredictor(spec, Limits(120, 3072), allow_label=True) as sb:
        sb.fit(train)
        streamed = sb.stream(test)
        by_frame = _frame_by_frame(sb, test)
    assert len(streamed.beliefs) == len(test)
    for got, want, tr in zip(streamed.beliefs, by_frame, test, strict=True):
        assert got.shape == (len(tr), test.layout.n_targets)
        assert np.array_equal(got, want)
    if name == "oracle":  # the label reached the upper bound in the one-message path too
        finals = [int(b[-1].argmax()) for b in streamed.beliefs]
        assert finals == [int(tr.target) for tr in test]
    assert [len(x) for x in streamed.latency_ms] == [len(tr) for tr in test]
    assert np.all(np.isfinite(streamed.all_latency_ms)) and np.all(streamed.all_latency_ms >= 0)


@pytest.mark.slow
def test_a_submission_stream_equals_the_predictor_in_this_process(split) -> None:
    spec = importlib.util.spec_from_file_location("bad_predictors_stream", GOOD.rpartition(":")[0])
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    train, test = split
    with SandboxedPredictor(FactorySpec(GOOD), Limits(120, 3072)) as sb:
        sb.fit(train)
        streamed = sb.stream(test)
    local = _frame_by_frame(module.good().fit(train), test)
    for got, want in zip(streamed.beliefs, local, strict=True):
        assert np.array_equal(got, want)
    assert streamed.forecasts == [[None] * len(tr) for tr in test]


@pytest.mark.slow
def test_the_episodes_serve_the_stream_then_go_live(split) -> None:
    train, test = split
    with SandboxedPredictor(FactorySpec.builtin("pft"), Limits(120, 3072)) as sb:
        sb.fit(train)
        streamed = sb.stream(test)
        pred = ReplayOrLive(sb, streamed.beliefs, test)
        frames = frames_of(test[1])
        pred.expect(1)
        pred.reset(test.layout, start=test[1].start if test[1].start >= 0 else None)
        served = [pred.update(f).probs for f in frames[:3]]
        assert np.array_equal(np.array(served), streamed.beliefs[1][:3])
        moved = dataclasses.replace(frames[3], hand=frames[3].hand + 0.05)
        live = pred.update(moved).probs  # a re-targeted hand: the live predictor answers
        sb.reset(test.layout, start=test[1].start if test[1].start >= 0 else None)
        for f in frames[:3]:
            sb.update(f)
        assert np.array_equal(live, sb.update(moved).probs)


@pytest.mark.slow
def test_a_submission_never_holds_the_rest_of_its_reach(split) -> None:
    """A submission that searches the call stack for the reach's frames finds them when a
    whole reach arrives in one message (the built-ins' path, driven here directly) and never
    through `stream`, which calls a submission frame by frame."""
    train, test = split
    peeks = FactorySpec(f"{ROOT}/tests/fixtures/attacks/peeks_ahead.py:make")
    k = test.layout.n_targets
    with SandboxedPredictor(peeks, Limits(120, 3072)) as sb:
        sb.fit(train)
        streamed = sb.stream(test)
        start = test[0].start if test[0].start >= 0 else None
        one_message, _ = sb._stream_reach(test.layout, start, None, test[0])
    assert all(np.allclose(b, 1.0 / k) for b in streamed.beliefs), "it saw frames ahead"
    assert one_message[0].probs.max() == 1.0, "the attack should see a whole reach at once"


def test_only_the_entry_modules_ask_an_entry_its_kind() -> None:
    """The runner, the cells and the sandboxes call the entry's handle
    (`leaderboard.execution.handles`):
    no comparison of a ``kind`` with an entry kind outside `entries` and `handles`."""
    kinds = {"builtin", "submission", "policy"}
    found = []
    for path in sorted((ROOT / "leaderboard").rglob("*.py")):
        if path.name in ("entries.py", "handles.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if not isinstance(node, ast.Compare):
                continue
            sides = [node.left, *node.comparators]
            asks = any(isinstance(s, ast.Attribute) and s.attr == "kind" for s in sides)
            names = {s.value for s in sides if isinstance(s, ast.Constant)}
            if asks and names & kinds:
                found.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not found, f"branch on the entry's handle instead: {found}"
