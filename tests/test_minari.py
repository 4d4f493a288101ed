"""Minari datasets of the envs (`baselines.minari_record`, ``reach-envs record-dataset``):
written under ``MINARI_DATASETS_PATH``, loaded back, iterated, their env recovered, each episode
replayed exactly from its stored seed and actions; the metadata names the env spec, the policy
and the predictor or run; ``reach-envs render --run`` shows a trained policy.

A few short episodes each; the run folder is a tiny PPO run (its quality does not matter).
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("minari")
if not any(importlib.util.find_spec(m) for m in ("h5py", "pyarrow")):
    pytest.skip('no Minari storage backend: pip install "minari[hdf5]"', allow_module_level=True)
import minari

from baselines.minari_record import POLICIES, record_dataset
from leaderboard.cli.envs import main

pytestmark = pytest.mark.filterwarnings("ignore::DeprecationWarning")
HANDOVER = "ReachEnvs/Handover-v0"


@pytest.fixture(autouse=True)
def _datasets_path(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """Every dataset of a test in its own folder (Minari's variable, respected)."""
    root = tmp_path / "minari"
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(root))
    return root


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    from baselines.rl import train

    return train(
        "ReachEnvs/Grid2x2-v0",
        predictor="none",
        steps=64,
        out=tmp_path_factory.mktemp("run"),
        hyperparams={"n_steps": 32, "batch_size": 32, "n_epochs": 1},
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
    )


def _flat(tree: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(tree, dict):
        out: dict[str, Any] = {}
        for k, v in tree.items():
            out.update(_flat(v, f"{prefix}{k}/"))
        return out
    return {prefix.rstrip("/"): tree}


def _replay(dataset: Any, episode: Any) -> tuple[list[Any], list[float]]:
    """The recovered env reset with the episode's stored seed, stepped with its actions."""
    seed = next(iter(dataset.storage.get_episode_metadata([episode.id])))["seed"]
    env = dataset.recover_environment()
    try:
        obs, _ = env.reset(seed=int(seed))
        observations, rewards = [obs], []
        for a in episode.actions:
            obs, r, *_ = env.step(int(a))
            observations.append(obs)
            rewards.append(r)
    finally:
        env.close()
    return observations, rewards


def test_oracle_dataset_loads_iterates_recovers_and_replays(_datasets_path: Path) -> None:
    record_dataset("oracle", 3, "reach-envs/handover-oracle-v0", HANDOVER, seed=7)
    assert (_datasets_path / "reach-envs" / "handover-oracle-v0").is_dir()
    ds = minari.load_dataset("reach-envs/handover-oracle-v0")
    meta = ds.storage.metadata
    assert ds.total_episodes == 3 and meta["algorithm_name"] == "oracle"
    assert ds.spec.env_spec.id == HANDOVER and ds.spec.env_spec.max_episode_steps is not None
    assert meta["reach_envs"]["policy"] == "oracle" and meta["reach_envs"]["seeds"] == [7, 9]
    episodes = list(ds.iterate_episodes())
    assert sum(len(e) for e in episodes) == ds.total_steps
    for ep in episodes:
        n = len(ep.actions)
        assert ep.observations["hand"].shape == (n + 1, 10, 3)
        assert ep.terminations[-1] and not ep.terminations[:-1].any()
        assert ep.actions[0] >= 1 and not ep.actions[1:].any()  # the oracle commits at once
        assert ep.rewards.sum() > gym_threshold()  # the oracle beats the reward threshold
        observations, rewards = _replay(ds, ep)
        np.testing.assert_array_equal(np.array(rewards), ep.rewards)
        for key in ("hand", "robot_q", "commitment"):
            np.testing.assert_array_equal(
                np.stack([o[key] for o in observations]), ep.observations[key]
            )


def gym_threshold() -> float:
    import gymnasium as gym

    import reach_envs  # noqa: F401

    return float(gym.spec(HANDOVER).reward_threshold)


def test_infos_are_stored_for_every_step_with_the_envs_keys() -> None:
    import gymnasium as gym

    ds = record_dataset("random", 2, "sort-random-v1", "ReachEnvs/SortBins-v0", seed=3)
    env = gym.make("ReachEnvs/SortBins-v0")
    try:
        _, info = env.reset(seed=3)
    finally:
        env.close()
    for ep in ds.iterate_episodes():
        stored = _flat(ep.infos)
        assert set(stored) == set(_flat(info))
        assert all(len(v) == len(ep.actions) + 1 for v in stored.values())
        assert stored["sensor_frames/hand"].shape == (len(ep.actions) + 1, 1, 3)
        assert stored["task_prior"].shape == (len(ep.actions) + 1, 4)
    first = next(iter(ds.iterate_episodes()))
    np.testing.assert_array_equal(
        _flat(first.infos)["sensor_frames/hand"][0], info["sensor_frames"]["hand"]
    )
    no_infos = record_dataset(
        "wait", 1, "sort-wait-v0", "ReachEnvs/SortBins-v0", record_infos=False
    )
    assert not next(iter(no_infos.iterate_episodes())).infos


def test_threshold_policy_names_its_predictor() -> None:
    ds = record_dataset(
        "threshold", 2, "handover-nd-v0", HANDOVER, predictor="nearest_direction", threshold=0.5
    )
    meta = ds.storage.metadata
    assert meta["algorithm_name"] == "threshold (nearest_direction, 0.5)"
    pred = meta["reach_envs"]["predictor"]
    assert pred["name"] == "nearest_direction" and pred["threshold"] == 0.5 and pred["config"]
    committed = [ep.actions[ep.actions > 0] for ep in ds.iterate_episodes()]
    assert any(len(c) for c in committed)
    with pytest.raises(ValueError, match="upper bound"):
        record_dataset("threshold", 1, "handover-or-v0", HANDOVER, predictor="oracle")
    with pytest.raises(ValueError, match="--predictor NAME or --checkpoint"):
        record_dataset("threshold", 1, "handover-none-v0", HANDOVER)


def test_run_folder_policy_is_recorded_in_the_runs_env(run_dir: Path) -> None:
    ds = record_dataset("run", 2, "grid-ppo-v0", run_dir=run_dir)
    meta = ds.storage.metadata
    assert ds.spec.env_spec.id == "ReachEnvs/Grid2x2-v0"
    assert ds.spec.env_spec.kwargs == {"layout": "grid_2x2", "flatten": True}
    run = meta["reach_envs"]["run"]
    assert run["path"] == str(run_dir.resolve()) and run["algo"] == "ppo"
    assert meta["algorithm_name"].startswith("run (ppo, ")
    ep = next(iter(ds.iterate_episodes()))
    observations, rewards = _replay(ds, ep)
    np.testing.assert_array_equal(np.stack(observations), ep.observations)
    np.testing.assert_array_equal(np.array(rewards), ep.rewards)


def test_render_shows_a_trained_run(run_dir: Path, tmp_path: Path, capsys) -> None:
    from PIL import Image

    gif = tmp_path / "run.gif"
    assert main(["render", "--run", str(run_dir), "--out", str(gif)]) == 0
    with Image.open(gif) as im:
        assert im.n_frames > 3
    assert main(["render", "--run", str(run_dir), "--policy", "wait", "--out", "x.gif"]) == 2
    assert "leave --policy out" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["render", HANDOVER, "--policy", "smart"])
    assert "invalid choice: 'smart'" in capsys.readouterr().err


def test_cli_records_and_refuses_what_it_cannot_do(capsys, monkeypatch) -> None:
    args = [
        "record-dataset",
        "--env",
        HANDOVER,
        "--policy",
        "wait",
        "--episodes",
        "1",
        "--out",
        "cli/handover-wait-v0",
        "--no-progress",
    ]
    assert main(args) == 0
    assert "wrote the Minari dataset 'cli/handover-wait-v0': 1 episodes" in capsys.readouterr().out
    assert main(args) == 2
    assert "already exists" in capsys.readouterr().err
    assert main([*args[:-3], "--out", "no-version"]) == 2
    assert "(namespace/)name-vN" in capsys.readouterr().err
    assert main(["record-dataset", "--env", HANDOVER, "--episodes", "1", "--out", "a-v0"]) == 2
    assert "--policy NAME or --run RUN" in capsys.readouterr().err
    assert set(POLICIES) == {"oracle", "wait", "random", "threshold", "run"}
    import baselines.minari_record as mr

    real = mr.importlib.util.find_spec
    monkeypatch.setattr(
        mr.importlib.util, "find_spec", lambda name: None if name == "minari" else real(name)
    )
    assert main([*args[:-2], "cli/other-v0"]) == 2
    assert 'pip install "reach-envs[minari]"' in capsys.readouterr().err


def test_minari_data_collector_records_the_env_infos() -> None:
    """Minari's own collector (needs jax, ``minari[create]``) on the env's infos."""
    pytest.importorskip("jax")
    import gymnasium as gym
    from minari import DataCollector

    env = DataCollector(gym.make(HANDOVER), record_infos=True)
    try:
        for seed in (0, 1):
            env.reset(seed=seed)
            done = False
            while not done:
                *_, te, tr, _ = env.step(0)
                done = te or tr
        ds = env.create_dataset("collector/handover-wait-v0")
    finally:
        env.close()
    assert ds.total_episodes == 2
    assert "hand_path_m" in next(iter(ds.iterate_episodes())).infos
