"""Tests of `baselines.rl` (train / evaluate run folders) and its `reach-envs` commands.

Most tests use `RevealEnv`, a tiny deterministic env without PyBullet whose observation reveals
the target gradually; one smoke test trains PPO with the PFT belief on ``Handover-v0``.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium import spaces

from baselines.rl import (
    RunFolderError,
    algos_for,
    check_algo_fits,
    evaluate,
    rebuild_env,
    run_episodes,
    spec_record,
    train,
)

pytestmark = pytest.mark.slow  # training runs

torch.set_num_threads(1)

REVEAL_ID = "RLTest/Reveal-v0"
#: The `reach-envs train` flags of a tiny CLI run: no predictor, 64 steps, no evaluation, no
#: checkpoints, no progress bar (the last flag, so `argv[:-1]` drops only the progress bar).
TINY_TRAIN_FLAGS = (
    "--predictor none --steps 64 --hp n_steps=32 --hp batch_size=32 "
    "--eval-freq 0 --checkpoint-freq 0 --no-progress"
).split()


class RevealEnv(gym.Env):
    """K targets; the observation is ``[elapsed, cue (K,), commitment one-hot (K+1)]``. The cue
    is zero at the first step and then the true target's one-hot (so a commit at step 0 is a
    guess and a commit at step 1 can be right for sure). Action 0 waits, k commits to k-1.
    Reward at the end: +1 correct (+0.5·(1 - decision_fraction)), -1 wrong or none."""

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, n_targets: int = 3, horizon: int = 8) -> None:
        self.k, self.horizon = int(n_targets), int(horizon)
        self.action_space = spaces.Discrete(self.k + 1)
        self.observation_space = spaces.Box(0.0, 1.0, (2 * self.k + 2,), np.float32)

    def _obs(self) -> np.ndarray:
        cue = np.zeros(self.k, np.float32)
        if self._t >= 1:
            cue[self._target] = 1.0
        com = np.zeros(self.k + 1, np.float32)
        com[self._commit + 1] = 1.0
        return np.concatenate([[self._t / self.horizon], cue, com]).astype(np.float32)

    def _info(self) -> dict[str, Any]:
        return {
            "true_target": self._target,
            "commitment": self._commit,
            "decision_time_s": self._dt,
            "decision_fraction": self._dt / self.horizon,
            "correct": self._commit == self._target,
            "conflict": False,
            "ti": 10.0 * (0.0 if math.isnan(self._dt) else self._dt),
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._target = int(self.np_random.integers(self.k))
        self._t, self._commit, self._dt = 0, -1, math.nan
        return self._obs(), self._info()

    def step(self, action: Any):
        a = int(action)
        if a > 0 and a - 1 != self._commit:
            self._commit, self._dt = a - 1, float(self._t)
        self._t += 1
        done = self._t >= self.horizon
        r = 0.0
        if done:
            ok = self._commit == self._target
            r = 1.0 + 0.5 * (1.0 - self._dt / self.horizon) if ok else -1.0
        return self._obs(), r, done, False, self._info()

    def oracle_action(self) -> int:
        return self._target + 1


if REVEAL_ID not in gym.registry:
    gym.register(REVEAL_ID, entry_point=f"{__name__}:RevealEnv")


def _mean_return(env: gym.Env, policy, n: int = 60) -> float:
    rows = run_episodes(env, policy, [10_000 + i for i in range(n)])
    return float(rows["reward"].mean())


@pytest.fixture(scope="module")
def reveal_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("runs") / "reveal"
    return train(
        REVEAL_ID,
        algo="ppo",
        predictor="none",
        steps=6144,
        out=out,
        seed=3,
        env_kwargs={},
        hyperparams={"n_steps": 256, "batch_size": 64, "learning_rate": 3e-3},
        eval_freq=2048,
        eval_episodes=5,
        checkpoint_freq=4096,
        progress_bar=False,
    )


def test_training_learns_above_random(reveal_run: Path) -> None:
    """The trained policy's mean return is far above a uniform-random policy's (~ -0.3) and near
    the optimum (commit right at step 1: 1 + 0.5·(1 - 1/8) ≈ 1.44)."""
    env = rebuild_env(reveal_run)
    rng = np.random.default_rng(0)
    random_ret = _mean_return(env, lambda o, i: int(rng.integers(env.action_space.n)))
    from baselines.rl import load_model

    model = load_model(reveal_run)
    trained = _mean_return(env, lambda o, i: int(model.predict(o, deterministic=True)[0]))
    env.close()
    assert random_ret < 0.2
    assert trained > random_ret + 1.0, (trained, random_ret)
    assert trained > 1.2


def test_run_folder_contents(reveal_run: Path) -> None:
    cfg = json.loads((reveal_run / "config.json").read_text())
    assert cfg["env_id"] == REVEAL_ID and cfg["algo"] == "ppo" and cfg["seed"] == 3
    assert cfg["hyperparams"]["learning_rate"] == 3e-3
    assert cfg["predictor"] == {"name": "none", "config": None, "checkpoint": None}
    assert "stable-baselines3" in cfg["versions"] and "numpy" in cfg["versions"]
    assert (reveal_run / "model.zip").is_file()
    assert list((reveal_run / "checkpoints").glob("model_*_steps.zip"))
    assert (reveal_run / "eval" / "evaluations.npz").is_file()
    assert any((reveal_run / "tb").rglob("events.out.tfevents.*"))
    # no predictor in the stack: the spec serializes and rebuilds the same env
    spec = gym.envs.registration.EnvSpec.from_json(cfg["env_spec"]["to_json"])
    assert spec.id == REVEAL_ID


def test_evaluate_rebuilds_stack_and_writes_summary(reveal_run: Path) -> None:
    env = rebuild_env(reveal_run)
    cfg = json.loads((reveal_run / "config.json").read_text())
    assert spec_record(env) == cfg["env_spec"]
    env.close()
    s = evaluate(reveal_run, episodes=40, seed=1)
    assert (reveal_run / "summary.json").is_file() and (reveal_run / "summary.png").is_file()
    assert json.loads((reveal_run / "summary.json").read_text())["episodes"] == 40
    # the oracle commits at the first step and is always right: return exactly 1.5
    assert s["oracle"]["accuracy"]["mean"] == 1.0
    assert s["oracle"]["reward"]["mean"] == pytest.approx(1.5)
    assert s["oracle"]["decision_time_s"]["mean"] == 0.0
    p = s["policy"]
    for m in ("reward", "accuracy", "decision_fraction", "conflict_rate", "ti"):
        assert p[m]["lo"] <= p[m]["mean"] <= p[m]["hi"], m
    assert p["accuracy"]["mean"] > 0.9
    assert s["policy_sampled"]["reward"]["n"] == 40  # the same episodes, sampled actions
    again = evaluate(reveal_run, episodes=40, seed=1, plot=False)
    assert again["policy_sampled"] == s["policy_sampled"]  # seeded sampling reproduces
    assert "threshold_rule" not in s  # no predictor: nothing to threshold


def test_tampered_config_is_detected(reveal_run: Path, tmp_path: Path) -> None:
    """Changing the env kwargs after training breaks the recorded spec: a clear error."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(reveal_run, run)
    cfg = json.loads((run / "config.json").read_text())
    cfg["env_kwargs"] = {"horizon": 5}
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(RunFolderError, match="differs from the recorded"):
        rebuild_env(run)


@pytest.mark.parametrize(
    "damage, match",
    [
        ("no_config", "config.json: missing"),
        ("bad_json", "config.json: corrupted JSON"),
        ("no_model", "model.zip: missing"),
        ("bad_model", "model.zip: corrupted"),
    ],
)
def test_bad_run_folder_errors(reveal_run: Path, tmp_path: Path, damage: str, match: str) -> None:
    import shutil

    run = tmp_path / "run"
    shutil.copytree(reveal_run, run)
    if damage == "no_config":
        (run / "config.json").unlink()
    elif damage == "bad_json":
        (run / "config.json").write_text("{ not json")
    elif damage == "no_model":
        (run / "model.zip").unlink()
    else:
        (run / "model.zip").write_bytes(b"garbage, not a zip")
    with pytest.raises(RunFolderError, match=match) as err:
        evaluate(run, episodes=2)
    assert "reach-envs train" in str(err.value)  # names the fix


def test_missing_run_folder(tmp_path: Path) -> None:
    with pytest.raises(RunFolderError, match="no such run folder"):
        evaluate(tmp_path / "nope", episodes=2)


@pytest.mark.parametrize("algo", ["sac", "td3", "ddpg"])
def test_algorithm_not_fitting_discrete_actions(algo: str, tmp_path: Path) -> None:
    with pytest.raises(ValueError, match=r"algorithms that fit: \['ppo', 'a2c', 'dqn'\]"):
        train(REVEAL_ID, algo=algo, predictor="none", steps=10, out=tmp_path, env_kwargs={})
    assert not (tmp_path / "config.json").exists()


def test_unknown_names() -> None:
    with pytest.raises(ValueError, match="unknown algorithm 'ppo2'"):
        check_algo_fits("ppo2", spaces.Discrete(3))
    with pytest.raises(ValueError, match="unknown predictor 'pfft'"):
        train(REVEAL_ID, predictor="pfft", steps=10, out="unused", env_kwargs={})
    with pytest.raises(ValueError, match="unknown actions 'best'"):
        train(REVEAL_ID, predictor="none", actions="best", steps=10, out="unused", env_kwargs={})
    with pytest.raises(ValueError, match="needs a predictor"):
        train(REVEAL_ID, predictor="none", actions="top", steps=10, out="unused", env_kwargs={})
    assert algos_for(spaces.Box(0, 1, (2,))) == ["ppo", "a2c", "sac", "td3", "ddpg"]


@pytest.mark.parametrize("algo", ["a2c", "dqn"])
def test_other_algorithms_train(algo: str, tmp_path: Path) -> None:
    run = train(
        REVEAL_ID,
        algo=algo,
        predictor="none",
        steps=300,
        out=tmp_path,
        env_kwargs={},
        hyperparams={"learning_starts": 50} if algo == "dqn" else None,
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
    )
    s = evaluate(run, episodes=5, plot=False)
    assert s["algo"] == algo and s["policy"]["reward"]["n"] == 5


def test_summary_cis_are_the_shared_bootstrap() -> None:
    """`summarize` gives every metric `human_models.stats.bootstrap_ci` as a record."""
    from baselines.rl import summarize
    from human_models.stats import bootstrap_ci

    x = np.random.default_rng(0).normal(2.0, 1.0, 50)
    rows = {"reward": x, "decision_time_s": np.array([math.nan, 1.0, 1.0])}
    s = summarize(rows, seed=3)
    assert s["reward"] == asdict(bootstrap_ci(x, seed=3))
    assert s["decision_time_s"]["n"] == 2


def test_cli_train_and_evaluate(tmp_path: Path, capsys) -> None:
    """``reach-envs train`` writes a run folder that ``reach-envs evaluate`` scores; an
    algorithm that cannot act in the scenes' ``Discrete`` actions is not offered."""
    from leaderboard.cli.envs import main

    out = tmp_path / "cli"
    argv = ["train", "--env", REVEAL_ID, "--out", str(out), *TINY_TRAIN_FLAGS]
    assert main(argv) == 0
    assert json.loads((out / "config.json").read_text())["hyperparams"]["n_steps"] == 32
    assert main(["evaluate", str(out), "--episodes", "3"]) == 0
    printed = capsys.readouterr().out
    assert "3 test episodes" in printed and "oracle" in printed
    with pytest.raises(SystemExit):
        main([*argv[:-1], "--algo", "sac"])
    assert "invalid choice: 'sac'" in capsys.readouterr().err
    assert main(["evaluate", str(tmp_path / "nope")]) == 2
    assert "no such run folder" in capsys.readouterr().err


def test_handover_smoke_pft_stack(tmp_path: Path) -> None:
    """A few hundred PPO steps on Handover-v0 with the PFT belief and belief-ranked actions, 2
    envs in processes; the run folder rebuilds the same wrapper stack and predictor, and
    `evaluate` scores all three."""
    from baselines.io import load_predictor

    run = train(
        "ReachEnvs/Handover-v0",
        algo="ppo",
        predictor="pft",
        steps=256,
        out=tmp_path / "h",
        n_envs=2,
        seed=0,
        predictor_n_per_class=3,
        hyperparams={"n_steps": 64, "batch_size": 64, "n_epochs": 1},
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
    )
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["trained_steps"] >= 256 and cfg["n_envs"] == 2
    wrappers = [w["name"] for w in cfg["env_spec"]["additional_wrappers"]]
    assert wrappers == ["PredictorObservation", "BeliefRankActions"]
    assert cfg["env_spec"]["additional_wrappers"][0]["kwargs"]["predictor"]["predictor"] == "pft"
    assert cfg["actions"] == "top" and cfg["hyperparams"]["ent_coef"] == 0.0  # actions="auto"
    env = rebuild_env(run)
    assert spec_record(env) == cfg["env_spec"]
    assert env.observation_space.shape == tuple(cfg["observation_shape"])
    assert env.action_space == spaces.Discrete(2)
    k = env.unwrapped.layout.n_targets
    obs, _ = env.reset(seed=0)
    # the belief (K), its top and entropy, then BeliefRankActions' committed-to-top flag
    assert obs[-(k + 3) : -3].sum() == pytest.approx(1.0, abs=1e-5) and obs[-1] == 0.0
    obs, *_ = env.step(1)  # commit to the top target
    committed = env.unwrapped.task.state.commitment
    assert committed >= 0 and obs[-1] == float(int(np.argmax(obs[-(k + 3) : -3])) == committed)
    env.close()
    assert load_predictor(run / "predictor.npz").config.to_dict() == cfg["predictor"]["config"]
    s = evaluate(
        run, episodes=6, tune_episodes=4, thresholds=(0.6, 0.9), min_fractions=(0.0,), plot=False
    )
    assert s["threshold_rule"]["threshold"] in (0.6, 0.9)
    assert s["oracle"]["accuracy"]["mean"] == 1.0
    assert {"policy", "threshold_rule", "oracle"} <= set(s)


def test_action_repeat_in_stack(tmp_path: Path) -> None:
    """``action_repeat=2`` halves the decisions per episode, keeps the return of a fixed policy,
    and is recorded in (and rebuilt from) the run folder's wrapper stack."""
    from baselines.rl import make_env_stack

    plain, rep = make_env_stack(REVEAL_ID), make_env_stack(REVEAL_ID, action_repeat=2)
    for env, n_dec in ((plain, 8), (rep, 4)):
        env.reset(seed=5)
        target = env.unwrapped._target
        steps, ret, done = 0, 0.0, False
        while not done:
            _, r, term, trunc, _ = env.step(0 if steps == 0 else target + 1)
            steps, ret, done = steps + 1, ret + r, term or trunc
        assert steps == n_dec
        assert ret == pytest.approx(1.0 + 0.5 * (1 - (1 if env is plain else 2) / 8))
    run = train(
        REVEAL_ID,
        predictor="none",
        steps=64,
        out=tmp_path,
        env_kwargs={},
        action_repeat=2,
        hyperparams={"n_steps": 32, "batch_size": 32},
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
    )
    cfg = json.loads((run / "config.json").read_text())
    assert [w["name"] for w in cfg["env_spec"]["additional_wrappers"]] == ["ActionRepeat"]
    assert cfg["env_spec"]["additional_wrappers"][0]["kwargs"] == {"repeat": 2}
    assert spec_record(rebuild_env(run)) == cfg["env_spec"]


def test_iqm_and_its_stratified_bootstrap_ci() -> None:
    """IQM: the mean of the middle half (rliable: ``trim_mean(x, 0.25)``); its CI holds the
    point, is seeded, and resamples runs within each task: tasks whose runs agree give a
    zero-width CI however far apart the tasks are."""
    from baselines.rl.seeds import iqm, iqm_ci

    x = np.array([100.0, 2.0, 4.0, 1.0, 3.0, -50.0, 5.0, 6.0])
    assert iqm(x) == pytest.approx(np.sort(x)[2:6].mean())
    assert iqm([1.0, 2.0]) == 1.5 and math.isnan(iqm([math.nan]))
    ci = iqm_ci(x, seed=1)
    assert ci.lo <= ci.mean <= ci.hi and ci.lo < ci.hi and ci == iqm_ci(x, seed=1)
    tasks = np.tile([0.0, 10.0, 1000.0], (5, 1))  # 5 runs x 3 tasks, runs agree per task
    flat = iqm_ci(tasks, seed=0)
    assert flat.lo == flat.mean == flat.hi == pytest.approx(iqm(tasks))
    assert iqm_ci(tasks.ravel(), seed=0).hi > flat.hi  # pooled cells do vary


def test_multi_seed_train_and_evaluate(tmp_path: Path, capsys) -> None:
    """``reach-envs train --seeds`` writes one run folder per seed; ``reach-envs evaluate`` of
    the seeds folder scores each seed as `evaluate` does alone and aggregates them by IQM."""
    from baselines.rl.seeds import iqm, read_seeds_manifest, seed_folder
    from leaderboard.cli.envs import main

    out = tmp_path / "seeds"
    seeds = ["--seeds", "0", "1", "2", "3"]
    argv = ["train", "--env", REVEAL_ID, "--out", str(out), *TINY_TRAIN_FLAGS, *seeds]
    assert main(argv) == 0
    assert read_seeds_manifest(out)["seeds"] == [0, 1, 2, 3]
    cfgs = [json.loads((seed_folder(out, s) / "config.json").read_text()) for s in range(4)]
    assert [c["seed"] for c in cfgs] == [0, 1, 2, 3]
    assert main(["evaluate", str(out), "--episodes", "4", "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert "IQM of per-seed means" in printed and "per-seed reward, policy" in printed
    s = json.loads((out / "summary.json").read_text())
    alone = [evaluate(seed_folder(out, k), episodes=4, plot=False) for k in range(4)]
    per_seed = [a["policy"]["reward"]["mean"] for a in alone]
    assert s["per_seed"]["policy"] == pytest.approx(per_seed)
    assert s["policy"]["reward"]["mean"] == pytest.approx(iqm(per_seed))
    assert s["oracle"]["reward"]["mean"] == pytest.approx(alone[0]["oracle"]["reward"]["mean"])
    assert main([*argv[:-5], "--backend", "ray"]) == 2  # Ray runs several seeds
    assert "--seeds" in capsys.readouterr().err


def test_predictor_checkpoint_path(tmp_path: Path) -> None:
    """``predictor=`` a ``reach-envs train-predictor`` folder: the checkpoint is copied into the
    run folder (same bytes, its digest recorded) and used; one fitted on another layout is
    refused, naming both layouts."""
    from baselines.io import CheckpointError
    from human_models.fileio import file_sha256
    from leaderboard.cli.envs import main

    for layout in ("handover", "sort_bins"):
        argv = [
            "train-predictor",
            "nearest_direction",
            "--layout",
            layout,
            "--n-per-class",
            "2",
            "--out",
            str(tmp_path / layout),
        ]
        assert main(argv) == 0
    src = tmp_path / "handover" / "predictor.npz"
    run = train(
        "ReachEnvs/Handover-v0",
        predictor=tmp_path / "handover",
        steps=32,
        out=tmp_path / "run",
        hyperparams={"n_steps": 32, "batch_size": 32, "n_epochs": 1},
        eval_freq=0,
        checkpoint_freq=0,
        progress_bar=False,
    )
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["predictor"]["name"] == "nearest_direction" and cfg["actions"] == "top"
    assert cfg["predictor"]["source"]["sha256"] == file_sha256(src)
    assert (run / "predictor.npz").read_bytes() == src.read_bytes()
    with pytest.raises(CheckpointError, match=r"sort_bins.*handover"):
        train(
            "ReachEnvs/Handover-v0",
            predictor=tmp_path / "sort_bins" / "predictor.npz",
            steps=32,
            out=tmp_path / "bad",
            progress_bar=False,
        )
    with pytest.raises(ValueError, match="train-predictor"):
        train(
            "ReachEnvs/Handover-v0",
            predictor=str(tmp_path / "nothing"),
            steps=32,
            out=tmp_path / "bad2",
            progress_bar=False,
        )


def test_a_changed_time_limit_is_scored_only_when_allowed(reveal_run: Path, tmp_path: Path) -> None:
    """A run recorded under another TimeLimit is refused, scored with
    ``allow_time_limit_change`` (the difference in the summary, the same policy rows as the
    untouched run), and still refused when anything else changed."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(reveal_run, run)
    cfg = json.loads((run / "config.json").read_text())
    now = cfg["env_spec"]["max_episode_steps"]
    cfg["env_spec"]["max_episode_steps"] = 1234
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(RunFolderError, match="max_episode_steps"):
        evaluate(run, episodes=3, plot=False)
    s = evaluate(run, episodes=3, plot=False, allow_time_limit_change=True)
    assert s["spec_change"] == {"max_episode_steps": [1234, now]}
    same = evaluate(reveal_run, episodes=3, plot=False)
    assert s["policy"] == same["policy"] and "spec_change" not in same
    cfg["env_spec"]["id"] = "RLTest/Other-v0"
    (run / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(RunFolderError, match=r"not only in its time limit"):
        evaluate(run, episodes=3, plot=False, allow_time_limit_change=True)
