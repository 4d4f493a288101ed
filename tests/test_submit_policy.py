"""`reach-leaderboard submit-policy`: a trained RL run scored on the predictors' paired episodes.

A tiny PPO run (a few hundred steps; its quality does not matter) acts in a jailed child on a
small handover task; its record must hold the same episodes as a predictor's record of the task,
and its returns must equal an in-process replay of the run's own env stack on those episodes.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from leaderboard.protocol.suites import Suite, Task
from leaderboard.protocol.task_protocol import OnlineSpec, SplitSpec
from leaderboard.trust import wire
from leaderboard.trust.failures import SubmissionFailure

pytestmark = [
    pytest.mark.filterwarnings("ignore::DeprecationWarning"),
    pytest.mark.slow,  # trains PPO runs and scores them in the jail
]


def _task(name: str, layout: str, sensor: str, **kw: Any) -> Task:
    split = SplitSpec("random", test_fraction=0.25, unseen_people=1 / 3)
    online = OnlineSpec(n_episodes=4, confirm_candidates=1, confirm_episodes=2)
    return Task(
        name,
        layout,
        sensor,
        seeds=(0,),
        n_per_class=4,
        subjects=4,
        split=split,
        online=online,
        **{"time_budget_s": 180.0, **kw},
    )


HANDOVER = _task("handover", "handover", "mediapipe30")
SUITE = Suite(
    "policy-test",
    "1",
    (
        HANDOVER,
        _task("bins", "sort_bins", "vicon120"),
        _task("handover_kinect", "handover", "kinect30"),
    ),
)


def _train(out: Path, action_repeat: int, env_kwargs: dict[str, Any] | None = None) -> Path:
    from baselines.rl import train

    return train(
        "ReachEnvs/Handover-v0",
        predictor="pft",
        steps=128,
        out=out,
        seed=1000,
        predictor_seed=1000,
        predictor_n_per_class=2,
        action_repeat=action_repeat,
        hyperparams={"n_steps": 64, "batch_size": 32},
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
        env_kwargs=env_kwargs,
    )


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> dict[Any, Path]:
    """Tiny handover runs by action repeat, and ``"dict"``: the env's ``Dict`` observation
    (flattened by the stack's ``FlattenObservation``, not by the env)."""
    root = tmp_path_factory.mktemp("runs")
    out: dict[Any, Path] = {r: _train(root / f"repeat{r}", r) for r in (1, 3)}
    out["dict"] = _train(root / "dict", 1, env_kwargs={})
    return out


@pytest.fixture(scope="module")
def store(runs: dict[int, Path], tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A results folder holding the repeat-1 run's submission."""
    from leaderboard.cli.board_policy import submit_policy

    results, board = tmp_path_factory.mktemp("results"), tmp_path_factory.mktemp("board")
    status = submit_policy(
        runs[1],
        SUITE,
        name="ppo-tiny",
        results_dir=results,
        md_path=board / "b.md",
        html_path=board / "b.html",
    )
    assert status == 0
    return results


@pytest.fixture(scope="module")
def record(store: Path) -> dict[str, Any]:
    from leaderboard.protocol.store import load_results

    recs, skipped = load_results(store)
    assert not skipped and len(recs) == 1
    return recs[0]


def test_policy_record_has_the_predictors_paired_episodes(record: dict[str, Any]) -> None:
    from leaderboard.execution.entries import builtin_entries
    from leaderboard.execution.runner import run_suite

    pred = run_suite(
        builtin_entries(["nearest_direction"]), Suite("p", "1", (HANDOVER,)), progress=False
    )[0]["tasks"]["handover"]
    block = record["tasks"]["handover"]
    assert block["status"] == "ok" and block["kind"] == "policy"
    assert not {"per_reach", "primary", "m1", "latency_ms", "front_offline"} & set(block)
    ours, theirs = block["online"]["per_episode"], pred["online"]["per_episode"]
    for key in ("seed", "reach", "env_seed", "r_none", "r_oracle"):
        assert ours[key] == theirs[key], key
    assert block["online"]["n_episodes"] == HANDOVER.online.n_episodes
    assert block["online"]["rules"] == []
    assert "ppo" in block["online"]["policy"] and "actions=top" in block["online"]["policy"]
    assert record["predictor"]["kind"] == "policy"
    assert record["overall"]["score_name"] == "commit_score"
    assert record["overall"]["early_accuracy"] is None
    assert "_signature" in record


@pytest.mark.parametrize(
    ("task", "says"),
    [("bins", ["ReachEnvs/Handover-v0", "'sort_bins'"]), ("handover_kinect", ["'kinect30'"])],
)
def test_other_scene_or_sensor_is_not_applicable(
    task: str, says: list[str], record: dict[str, Any]
) -> None:
    block = record["tasks"][task]
    assert block["status"] == "skipped" and block["failure"]["cause"] == "not_applicable"
    assert all(s in block["message"] for s in says), block["message"]
    assert record["failures"] == [] and record["status"] == "partial"


def test_a_run_of_another_env_configuration_is_not_applicable(
    runs: dict[int, Path], tmp_path: Path
) -> None:
    from leaderboard.cli.board_policy import score_policy
    from leaderboard.execution.policy_entry import policy_entry

    run = tmp_path / "run"
    shutil.copytree(runs[1], run)
    cfg = json.loads((run / "config.json").read_text())
    cfg["env_kwargs"]["window"] = 5
    (run / "config.json").write_text(json.dumps(cfg))
    rec = score_policy(policy_entry(run, "w5"), Suite("p", "1", (HANDOVER,)), progress=False)
    block = rec["tasks"]["handover"]
    assert block["status"] == "skipped" and "['window']" in block["message"]


def _replay(run_dir: Path, per_episode: dict[str, list]) -> list[float]:
    """The run's returns on the recorded episodes, from its own env stack in this process."""
    from baselines.rl.runs import load_policy, read_run_config
    from baselines.rl.stack import stack_factory
    from leaderboard.protocol.data import prepare_task

    data = prepare_task(HANDOVER, 0)
    cfg = read_run_config(run_dir)
    replay = {"human_source": data.test_truth, "observed": data.test}
    cfg = {**cfg, "env_kwargs": {**cfg["env_kwargs"], **replay}}
    model, env = load_policy(run_dir), stack_factory(cfg, run_dir)()
    out = []
    for reach, env_seed in zip(per_episode["reach"], per_episode["env_seed"], strict=True):
        obs, _ = env.reset(seed=env_seed, options={"reach": reach})
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, _ = env.step(action)
            total, done = total + float(r), bool(term or trunc)
        out.append(total)
    env.close()
    return out


@pytest.mark.parametrize("repeat", [1, 3, "dict"])
def test_returns_equal_an_in_process_replay(
    repeat: Any, runs: dict[Any, Path], record: dict[str, Any]
) -> None:
    from leaderboard.cli.board_policy import score_policy
    from leaderboard.execution.policy_entry import policy_entry

    if repeat == 1:
        block = record["tasks"]["handover"]
    else:
        entry = policy_entry(runs[repeat], "ppo-repeat")
        block = score_policy(entry, Suite("p", "1", (HANDOVER,)), progress=False)["tasks"][
            "handover"
        ]
        run = block["predictor_info"]["run"]
        assert run["action_repeat"] == (1 if repeat == "dict" else repeat)
    pe = block["online"]["per_episode"]
    np.testing.assert_allclose(pe["reward"], _replay(runs[repeat], pe), atol=2e-5)


def _break(kind: str, src: Path, dst: Path) -> None:
    """A copy of a run folder broken in one way."""
    shutil.copytree(src, dst)
    if kind == "no_config":
        (dst / "config.json").unlink()
    elif kind == "bad_json":
        (dst / "config.json").write_text("{not json")
    elif kind == "no_model":
        (dst / "model.zip").unlink()
    elif kind == "no_predictor":
        (dst / "predictor.npz").unlink()


@pytest.mark.parametrize(
    ("kind", "says"),
    [
        ("no_config", "config.json: missing"),
        ("bad_json", "corrupted JSON"),
        ("no_model", "model.zip: missing"),
        ("no_predictor", "predictor checkpoint missing"),
    ],
)
def test_malformed_run_folder_is_refused(
    kind: str, says: str, runs: dict[int, Path], tmp_path: Path, capsys: pytest.CaptureFixture
) -> None:
    from leaderboard.cli.board import main

    bad = tmp_path / "run"
    _break(kind, runs[1], bad)
    results = tmp_path / "results"
    assert main(["submit-policy", str(bad), "--suite", "quick", "--results", str(results)]) == 2
    err = capsys.readouterr().err
    assert says in err and "reach-envs train" in err
    assert not results.exists() or not any(results.iterdir())


def _swap_predictor(run: Path, dst: Path) -> None:
    """A copy of `run` whose predictor was fitted on another scene (same name and config, so the
    run still loads): the policy raises at its first reset."""
    from baselines.rl.train import fit_predictor

    shutil.copytree(run, dst)
    cfg = json.loads((run / "config.json").read_text())["predictor"]
    pred = fit_predictor("ReachEnvs/SortBins-v0", "pft", cfg["config"], n_per_class=2, seed=0)
    pred.save(dst / "predictor.npz")


@pytest.mark.parametrize(
    ("kind", "cause"), [("weights", "factory"), ("crash", "update"), ("slow", "timeout")]
)
def test_broken_policy_is_a_failure_record(
    kind: str, cause: str, runs: dict[int, Path], tmp_path: Path
) -> None:
    from leaderboard.cli.board_policy import score_policy
    from leaderboard.execution.policy_entry import policy_entry
    from leaderboard.execution.policy_sandbox import POLICY_FIXES

    run, task = tmp_path / "run", HANDOVER
    if kind == "weights":
        shutil.copytree(runs[1], run)
        (run / "policy.pth").write_bytes(b"not torch weights")
    elif kind == "crash":
        _swap_predictor(runs[1], run)
    else:
        run, task = runs[1], _task("handover", "handover", "mediapipe30", time_budget_s=0.5)
    rec = score_policy(policy_entry(run, "broken"), Suite("p", "1", (task,)), progress=False)
    (f,) = rec["failures"]
    assert rec["status"] == "failed" and f["cause"] == cause and f["fix"] == POLICY_FIXES[cause]
    if kind == "crash":
        assert "fitted on layout 'sort_bins'" in f["detail"]


@pytest.mark.parametrize("action", [5, -1, True, "1", None, 1.0])
def test_an_action_outside_the_space_is_a_protocol_failure(
    action: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from leaderboard.execution.policy_sandbox import SandboxedPolicy
    from leaderboard.trust.sandbox import Limits

    sb = SandboxedPolicy(tmp_path, Limits(10.0, 0))
    reply = wire.decode(wire.encode("ok", {"action": action}))
    monkeypatch.setattr(sb, "_call", lambda *a, **k: reply)
    with pytest.raises(SubmissionFailure) as err:
        sb.act("policy_step", {"elapsed": np.zeros(1)}, {}, n_actions=5)
    assert err.value.cause == "protocol" and "Discrete(5)" in err.value.detail


def test_the_child_is_sent_no_label() -> None:
    import gymnasium as gym

    import reach_envs  # noqa: F401 - registers the ids
    from leaderboard.trust.child_policy import PUBLIC_INFO, public_info

    env = gym.make("ReachEnvs/Handover-v0")
    _, info = env.reset(seed=0)
    _, _, _, _, step_info = env.step(0)
    env.close()
    for i in (info, step_info):
        sent = public_info(i)
        assert set(sent) <= set(PUBLIC_INFO) and "sensor_frames" in sent
        assert not {"true_target", "correct", "reward_terms", "reach_duration_s"} & set(sent)


def test_a_sealed_run_scores_on_the_hidden_episodes(runs: dict[int, Path]) -> None:
    from leaderboard.cli.board_policy import score_policy
    from leaderboard.execution.policy_entry import policy_entry
    from leaderboard.protocol.data import prepare_task
    from leaderboard.protocol.online import references
    from leaderboard.trust.seal import Seal

    seal = Seal.from_secret("policy-test-secret-0123456789")
    rec = score_policy(
        policy_entry(runs[1], "ppo-sealed"), Suite("p", "1", (HANDOVER,)), seal=seal, progress=False
    )
    assert rec["sealed"] and rec["secret_sha256"] == seal.fingerprint
    pe = rec["tasks"]["handover"]["online"]["per_episode"]
    r_none, r_oracle = references(HANDOVER, prepare_task(HANDOVER, 0, seal), 0, seal)
    np.testing.assert_allclose(pe["r_none"], r_none, atol=1e-5)
    np.testing.assert_allclose(pe["r_oracle"], r_oracle, atol=1e-5)
    public, _ = references(HANDOVER, prepare_task(HANDOVER, 0), 0, None)
    assert not np.allclose(public, r_none)
