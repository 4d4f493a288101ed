"""RL Baselines3 Zoo as a client: the shipped hyperparameters, the flat observations SB3 takes
without a warning, and the docs page's train and enjoy commands."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

import reach_envs  # noqa: F401 - registers the ids
from baselines.rl.algos import DEFAULT_HYPERPARAMS
from reach_envs.hyperparams import ZOO_ALGOS, hyperparams_path
from reach_envs.registration import ENV_IDS, FLAT_ENV_IDS, flat_env_id

pytestmark = pytest.mark.slow  # RL Zoo training

ROOT = Path(__file__).resolve().parents[1]
#: Zoo algorithm -> the `reach-envs train` table its values come from
SOURCE = {"ppo": "ppo", "a2c": "a2c", "dqn": "dqn", "ppo_lstm": "ppo"}


def _load(algo: str) -> dict:
    return yaml.safe_load(hyperparams_path(algo).read_text())


@pytest.mark.parametrize("algo", sorted(ZOO_ALGOS))
def test_every_id_has_the_train_defaults(algo: str) -> None:
    table = _load(algo)
    assert set(ENV_IDS) | set(FLAT_ENV_IDS) <= set(table)
    for env_id in (*ENV_IDS, *FLAT_ENV_IDS):
        hp = dict(table[env_id])
        assert hp.pop("env_kwargs", None) == ({"flatten": True} if env_id in ENV_IDS else None)
        assert hp.pop("policy") == ("MlpLstmPolicy" if algo == "ppo_lstm" else "MlpPolicy")
        assert hp.pop("n_timesteps") == 200_000
        assert hp == DEFAULT_HYPERPARAMS[SOURCE[algo]]


@pytest.mark.parametrize("algo", sorted(ZOO_ALGOS))
def test_the_zoo_algorithm_takes_the_file(algo: str) -> None:
    """The Zoo's class of `algo` builds and learns with the file's values on a scene."""
    algos = pytest.importorskip("rl_zoo3.utils").ALGOS

    hp = dict(_load(algo)["ReachEnvs/SortBins-v0"])
    env = gym.make("ReachEnvs/SortBins-v0", **hp.pop("env_kwargs"))
    hp.pop("n_timesteps")
    try:
        if "batch_size" in hp and "n_steps" in hp:  # a short rollout: the test learns 32 steps
            hp.update(n_steps=16, batch_size=16)
        model = algos[algo](env=env, seed=0, device="cpu", **hp)
        model.learn(32)
        assert model.num_timesteps >= 32
    finally:
        env.close()


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_sb3_check_env_without_warnings(env_id: str) -> None:
    """SB3's `check_env` on the flat variant and on the id with ``flatten=True``, warnings as
    errors; the flat variant's observations are the Dict id's, flattened."""
    from stable_baselines3.common.env_checker import check_env

    flat, with_kwarg = gym.make(flat_env_id(env_id)), gym.make(env_id, flatten=True)
    as_dict = gym.make(env_id)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            check_env(flat)
            check_env(with_kwarg)
        assert flat.spec.max_episode_steps == as_dict.spec.max_episode_steps
        a, _ = flat.reset(seed=4)
        d, _ = as_dict.reset(seed=4)
        np.testing.assert_array_equal(a, gym.spaces.flatten(as_dict.observation_space, d))
        a, *_ = flat.step(0)
        d, *_ = as_dict.step(0)
        np.testing.assert_array_equal(a, gym.spaces.flatten(as_dict.observation_space, d))
    finally:
        for e in (flat, with_kwarg, as_dict):
            e.close()


def test_flat_id_of_a_bad_id() -> None:
    with pytest.raises(ValueError, match="Name-vN"):
        flat_env_id("ReachEnvs/Handover")


def _doc_commands() -> list[str]:
    text = (ROOT / "docs" / "rl_zoo.md").read_text()
    return re.findall(r"^python -m rl_zoo3\.\S+ .*$", text, flags=re.M)


def test_the_docs_commands_train_and_enjoy(tmp_path: Path) -> None:
    """The page's two commands, as written (512 steps), from a folder outside the repository:
    a saved model, then an evaluation of it."""
    pytest.importorskip("rl_zoo3")
    commands = _doc_commands()
    assert [c.split()[2] for c in commands] == ["rl_zoo3.train", "rl_zoo3.enjoy"]
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    env.pop("DISPLAY", None)
    out = []
    for command in commands:
        done = subprocess.run(
            ["bash", "-c", command], cwd=tmp_path, env=env, capture_output=True, text=True
        )
        assert done.returncode == 0, done.stderr[-3000:]
        out.append(done.stdout)
    run = tmp_path / "logs" / "ppo" / "ReachEnvs-Handover-v0_1"
    assert (run / "ReachEnvs-Handover-v0.zip").is_file()
    config = (run / "ReachEnvs-Handover-v0" / "config.yml").read_text()
    assert "flatten: true" in config and "MlpPolicy" in config
    assert re.search(r"Mean reward: -?\d", out[1]), out[1][-2000:]
