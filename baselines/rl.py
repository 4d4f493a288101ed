"""Train and evaluate stable-baselines3 robot policies on the reach-envs scenes.

A *run folder* written by `train` holds everything `evaluate` needs to rebuild the exact env
stack and score the policy:

- ``model.zip`` — the trained SB3 model (``best/``, ``checkpoints/``, ``eval/`` and ``tb/`` hold
  the periodic evaluation, checkpoints and TensorBoard logs);
- ``config.json`` — env id and kwargs, predictor name/config/checkpoint, algorithm and
  hyperparameters, seeds, package versions, and the env spec with its wrapper stack
  (`spec_record`);
- ``predictor.npz`` — the fitted predictor (`baselines.io`), when one is used.

The env stack is ``gym.make(env_id, **env_kwargs)`` → ``ActionRepeat`` (optional) →
``PredictorObservation(env, predictor)`` (optional; the belief added to the observation) →
``BeliefRankActions`` (with a predictor by default: 0 waits, 1 commits to the belief's top
target, so the policy learns *when* to commit) → ``FlattenObservation`` (only if the
observation is still a ``Dict``) → SB3's ``Monitor``.

Episodes and seeds: RL training uses env seeds ``seed .. seed + n_envs - 1`` (every later reach
comes from those RNG streams); the predictor is fitted on ``synthesize(layout, seed=
predictor_seed)``; the threshold rule is tuned on env seeds ``TUNE_SEED_BASE + i``; test episodes
use env seeds ``TEST_SEED_BASE + seed + i``. The three ranges never overlap.

Python example (the same as ``reach-envs train`` / ``reach-envs evaluate``)::

    from baselines.rl import train, evaluate
    run = train("ReachEnvs/Handover-v0", algo="ppo", predictor="pft", steps=200_000,
                out="runs/h1", n_envs=2, seed=0)
    summary = evaluate(run, episodes=500)
    print(summary["policy"]["reward"], summary["threshold_rule"]["reward"])
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time
import warnings
import zipfile
from collections.abc import Callable, Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import RecordConstructorArgs

#: SB3 algorithms by CLI name, with the action spaces they support (SB3 docs, "RL Algorithms").
ALGOS: dict[str, str] = {
    "ppo": "PPO",
    "a2c": "A2C",
    "dqn": "DQN",
    "sac": "SAC",
    "td3": "TD3",
    "ddpg": "DDPG",
}
ALGO_ACTION_SPACES: dict[str, tuple[str, ...]] = {
    "ppo": ("Box", "Discrete", "MultiDiscrete", "MultiBinary"),
    "a2c": ("Box", "Discrete", "MultiDiscrete", "MultiBinary"),
    "dqn": ("Discrete",),
    "sac": ("Box",),
    "td3": ("Box",),
    "ddpg": ("Box",),
}
#: Defaults per algorithm, updated by the user's ``hyperparams``. PPO/A2C: SB3 defaults but a
#: shorter rollout (episodes are 30–150 steps) and a small entropy bonus (the policy must keep
#: trying "wait" before the belief is sure).
DEFAULT_HYPERPARAMS: dict[str, dict[str, Any]] = {
    "ppo": {"n_steps": 512, "batch_size": 128, "ent_coef": 0.01, "gamma": 0.99},
    "a2c": {"n_steps": 16, "ent_coef": 0.01},
    "dqn": {"learning_starts": 500, "exploration_fraction": 0.3, "train_freq": 4},
    "sac": {},
    "td3": {},
    "ddpg": {},
}
PREDICTOR_NONE = "none"
#: Action modes of the env stack: ``targets`` = the env's own ``Discrete(K+1)`` (0 waits, k
#: commits to target k-1); ``top`` = `BeliefRankActions`: 0 waits, 1 commits to the belief's top
#: target (the threshold rule's policy class; needs a predictor).
ACTION_MODES: tuple[str, ...] = ("targets", "top")
#: `train`'s default: ``top`` with a predictor, ``targets`` without.
ACTIONS_AUTO = "auto"
#: Overrides of `DEFAULT_HYPERPARAMS` with ``actions="top"``: no entropy bonus. The policy then
#: only times its commit; an entropy bonus keeps the per-step commit probability soft, so the
#: sampled policy commits (at a random step) while the argmax policy never does (Handover-v0,
#: 240 s of PPO, 100-200 test episodes: argmax return -0.99 with ent_coef 0.01 while the
#: sampled training episodes earned ~0.75; 0.85 with ent_coef 0).
TOP_HYPERPARAMS: dict[str, dict[str, Any]] = {"ppo": {"ent_coef": 0.0}, "a2c": {"ent_coef": 0.0}}
CONFIG_FILE = "config.json"
MODEL_FILE = "model.zip"
PREDICTOR_FILE = "predictor.npz"
SUMMARY_FILE = "summary.json"
PLOT_FILE = "summary.png"
RUN_FORMAT = "reach-envs/rl-run"
RUN_VERSION = 1
#: Env-seed offsets of threshold tuning and test episodes (far from the training seeds).
TUNE_SEED_BASE = 500_000
TEST_SEED_BASE = 1_000_000
#: Threshold-rule grid swept on training episodes (top-probability threshold, earliest fraction).
THRESHOLDS: tuple[float, ...] = (0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 0.95)
#: min_fraction is `ThresholdCommit`'s elapsed fraction: time since the reach start over the
#: env's time limit (reach + ``max_hold_s``), so a 1 s reach ends near 0.25.
MIN_FRACTIONS: tuple[float, ...] = (0.0, 0.1, 0.2, 0.25, 0.3, 0.4)
#: Rows of an `evaluate` summary: the policy acting by its most probable action (SB3's
#: ``deterministic=True``), the same policy sampling its actions (a stochastic policy is what PPO
#: trains; seeded), the tuned threshold rule and the oracle.
SUMMARY_ROWS: tuple[str, ...] = ("policy", "policy_sampled", "threshold_rule", "oracle")
#: Metrics reported by `evaluate` (per-episode values; decision metrics over committed episodes).
METRICS: tuple[str, ...] = (
    "reward",
    "accuracy",
    "decision_time_s",
    "decision_fraction",
    "conflict_rate",
    "ti",
    "commit_rate",
)


#: Modules whose import registers predictors (`baselines.base.register`); imported on demand.
PREDICTOR_MODULES: tuple[str, ...] = (
    "baselines.pft",
    "baselines.gmm",
    "baselines.reference",
    "baselines.hint",
    "baselines.medirl",
    "baselines.fst_trans",
)


def register_predictors() -> list[str]:
    """Import every module of `PREDICTOR_MODULES` that exists; returns `baselines.available()`."""
    import importlib

    from baselines.base import available

    for mod in PREDICTOR_MODULES:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as exc:
            if exc.name != mod:
                raise
    return available()


class RunFolderError(ValueError):
    """A run folder is missing, incomplete or corrupted."""


# ---------------------------------------------------------------------------------------------
# algorithms
# ---------------------------------------------------------------------------------------------
def algo_class(algo: str) -> type:
    """The SB3 class of `algo` (a key of `ALGOS`, case-insensitive)."""
    key = algo.lower()
    if key not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; expected one of {sorted(ALGOS)}")
    import stable_baselines3

    return getattr(stable_baselines3, ALGOS[key])


def algos_for(action_space: Any) -> list[str]:
    """Algorithm names (keys of `ALGOS`) that support `action_space`."""
    kind = type(action_space).__name__
    return [a for a, kinds in ALGO_ACTION_SPACES.items() if kind in kinds]


def check_algo_fits(algo: str, action_space: Any) -> None:
    """`ValueError` naming the algorithms that fit when `algo` cannot act in `action_space`."""
    key = algo.lower()
    algo_class(key)  # validates the name
    if key not in algos_for(action_space):
        raise ValueError(
            f"algorithm {algo!r} does not support the action space {action_space} "
            f"({type(action_space).__name__}); algorithms that fit: {algos_for(action_space)}"
        )


# ---------------------------------------------------------------------------------------------
# the env stack
# ---------------------------------------------------------------------------------------------
class ActionRepeat(gym.Wrapper, RecordConstructorArgs):
    """Each action is applied for `repeat` env steps (one decision every `repeat` sensor
    frames); rewards are summed and the last info is returned, with the ``sensor_frames`` of
    every sub-step concatenated (so a `PredictorObservation` outside still sees every frame)."""

    def __init__(self, env: gym.Env, repeat: int) -> None:
        if int(repeat) < 1:
            raise ValueError(f"action repeat must be >= 1 step, got {repeat}")
        RecordConstructorArgs.__init__(self, repeat=int(repeat))
        gym.Wrapper.__init__(self, env)
        self.repeat = int(repeat)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        total, frames = 0.0, []
        for _ in range(self.repeat):
            obs, r, term, trunc, info = self.env.step(action)
            total += float(r)
            if info.get("sensor_frames"):
                frames.append(info["sensor_frames"])
            if term or trunc:
                break
        if len(frames) > 1:
            info = dict(info)
            info["sensor_frames"] = {k: np.concatenate([f[k] for f in frames]) for k in frames[-1]}
        return obs, total, term, trunc, info


def check_actions(actions: str, has_predictor: bool) -> None:
    """`ValueError` for an unknown action mode, or ``"top"`` without a predictor."""
    if actions not in ACTION_MODES:
        raise ValueError(
            f"unknown actions {actions!r}; expected one of {ACTION_MODES} (or {ACTIONS_AUTO!r} "
            "in train: 'top' with a predictor, else 'targets')"
        )
    if actions == "top" and not has_predictor:
        raise ValueError(
            "actions='top' commits to the belief's top target and needs a predictor; "
            "pass predictor='pft' (or another), or actions='targets'"
        )


def make_env_stack(
    env_id: str,
    env_kwargs: Mapping[str, Any] | None = None,
    predictor_path: str | os.PathLike[str] | None = None,
    action_repeat: int = 1,
    actions: str = "targets",
) -> Any:
    """``gym.make(env_id, **env_kwargs)``, then ``ActionRepeat`` (when `action_repeat` > 1: one
    decision every `action_repeat` frames), then `PredictorObservation` with the predictor saved
    at `predictor_path` (None: raw observations), then `BeliefRankActions` when `actions` is
    ``"top"`` (wait / commit to the belief's top target), then ``FlattenObservation`` if the
    observation is still a ``Dict``. Top-level and picklable through `functools.partial`
    (SubprocVecEnv)."""

    import reach_envs  # noqa: F401 - registers the ids

    check_actions(actions, predictor_path is not None)
    env = gym.make(env_id, **dict(env_kwargs or {}))
    if action_repeat > 1:
        env = ActionRepeat(env, action_repeat)
    if predictor_path is not None:
        from baselines.io import load_predictor

        register_predictors()
        from baselines.wrappers import PredictorObservation

        env = PredictorObservation(env, load_predictor(Path(predictor_path)))
        if actions == "top":
            from baselines.wrappers import BeliefRankActions

            env = BeliefRankActions(env, ranks=1)
    if isinstance(env.observation_space, gym.spaces.Dict):
        env = gym.wrappers.FlattenObservation(env)
    return env


def _json_safe(value: Any) -> Any:
    """`value` with predictors replaced by their name/config and numpy values by plain ones."""
    from baselines.base import Predictor

    if isinstance(value, Predictor):
        return {"predictor": value.name, "config": value.config.to_dict()}
    if isinstance(value, Mapping):
        return {str(k): _json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    return repr(value)


def spec_record(env: Any) -> dict[str, Any]:
    """A JSON-safe record of ``env.spec`` with its wrapper stack: id, entry point, kwargs and
    every wrapper that records its constructor arguments (name, entry point, kwargs; a predictor
    argument is recorded as its name and config). ``to_json`` holds ``env.spec.to_json()`` when
    the spec serializes (no predictor in the stack), else None."""
    spec = env.spec
    if spec is None:
        raise ValueError("the env has no spec; build it with gym.make (see make_env_stack)")
    try:
        as_json: str | None = spec.to_json()
    except (ValueError, TypeError):
        as_json = None
    return {
        "id": spec.id,
        "entry_point": spec.entry_point if isinstance(spec.entry_point, str) else None,
        "kwargs": _json_safe(spec.kwargs),
        "max_episode_steps": spec.max_episode_steps,
        "additional_wrappers": [
            {"name": w.name, "entry_point": w.entry_point, "kwargs": _json_safe(w.kwargs or {})}
            for w in spec.additional_wrappers
        ],
        "to_json": as_json,
    }


def _stack_factory(cfg: Mapping[str, Any], run_dir: Path) -> Callable[[], Any]:
    ckpt = cfg["predictor"]["checkpoint"]
    return partial(
        make_env_stack,
        cfg["env_id"],
        cfg["env_kwargs"],
        None if ckpt is None else str(run_dir / ckpt),
        int(cfg.get("action_repeat", 1)),
        str(cfg.get("actions", "targets")),
    )


# ---------------------------------------------------------------------------------------------
# predictor fitting
# ---------------------------------------------------------------------------------------------
def fit_predictor(
    env_id: str,
    name: str,
    config: Mapping[str, Any] | None = None,
    *,
    n_per_class: int = 10,
    seed: int = 0,
    sensor: str | None = None,
) -> Any:
    """Predictor `name` fitted on the scene's training reaches: ``synthesize(layout,
    n_per_class, sensor=<the env's sensor>, seed=seed)``."""
    from baselines.base import make
    from human_models.layouts import get_layout
    from human_models.synthesis import synthesize
    from reach_envs.registration import ENV_LAYOUTS

    if env_id not in ENV_LAYOUTS:
        raise ValueError(
            f"cannot fit a predictor for {env_id!r}: not a reach-envs scene "
            f"({sorted(ENV_LAYOUTS)}); use predictor='none'"
        )
    register_predictors()
    layout = get_layout(ENV_LAYOUTS[env_id])
    data = synthesize(
        layout, n_per_class=n_per_class, sensor=sensor or layout.default_sensor, seed=seed
    )
    return make(name, **dict(config or {})).fit(data)


# ---------------------------------------------------------------------------------------------
# train
# ---------------------------------------------------------------------------------------------
def train(
    env_id: str,
    *,
    algo: str = "ppo",
    predictor: str = "pft",
    steps: int = 200_000,
    out: str | os.PathLike[str] = "runs/run",
    n_envs: int = 1,
    seed: int = 0,
    env_kwargs: Mapping[str, Any] | None = None,
    predictor_config: Mapping[str, Any] | None = None,
    predictor_n_per_class: int = 10,
    predictor_seed: int = 0,
    hyperparams: Mapping[str, Any] | None = None,
    eval_freq: int = 10_000,
    eval_episodes: int = 20,
    checkpoint_freq: int = 50_000,
    vec_env: str = "auto",
    max_wall_s: float | None = None,
    action_repeat: int = 1,
    actions: str = ACTIONS_AUTO,
    progress_bar: bool = True,
    verbose: int = 0,
) -> Path:
    """Train an SB3 robot policy and write a run folder; returns its path.

    Args:
        env_id: a registered Gymnasium id (``ReachEnvs/...``).
        algo: a key of `ALGOS`; it must support the env's action space (else `ValueError`
            naming the ones that do).
        predictor: a registered predictor name (`baselines.available()`) fitted on the scene's
            synthesized training reaches and put in the observation with `PredictorObservation`,
            or ``"none"`` for raw observations.
        steps: total env steps of training (summed over the parallel envs).
        out: the run folder (created; an existing ``model.zip`` in it is overwritten).
        n_envs: parallel envs (``SubprocVecEnv`` when > 1 and ``vec_env="auto"``).
        seed: seed of the algorithm and of the training envs (seeds ``seed .. seed+n_envs-1``).
        env_kwargs: ``gym.make`` kwargs (default ``{"flatten": True}`` for reach-envs ids).
        predictor_config: predictor config options (`baselines.make`).
        predictor_n_per_class, predictor_seed: the predictor's training set (`fit_predictor`).
        hyperparams: algorithm kwargs overriding `DEFAULT_HYPERPARAMS`.
        eval_freq, eval_episodes: periodic evaluation (``EvalCallback``) every `eval_freq`
            total env steps over `eval_episodes` episodes (0 disables it).
        checkpoint_freq: a checkpoint every `checkpoint_freq` total steps (0 disables it).
        vec_env: ``"auto"``, ``"dummy"`` or ``"subproc"``.
        max_wall_s: stop training after this many seconds of wall time (None: no cap); the
            steps actually done are in ``config.json`` (``trained_steps``).
        action_repeat: one decision every `action_repeat` env steps (sensor frames); shortens
            the credit-assignment horizon of high-rate scenes (SortBins: 120 Hz).
        actions: ``"targets"`` (the env's actions), ``"top"`` (`BeliefRankActions`: wait or
            commit to the belief's top target; needs a predictor; PPO/A2C then default to no
            entropy bonus, `TOP_HYPERPARAMS`) or ``"auto"``: ``top`` with a predictor, else
            ``targets``.
        progress_bar: SB3's progress bar (needs ``rich`` and ``tqdm``).
    """
    import torch
    from stable_baselines3.common.callbacks import CallbackList, CheckpointCallback, EvalCallback
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    import reach_envs  # noqa: F401 - registers the ids
    from baselines.io import package_versions

    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    if action_repeat < 1:
        raise ValueError(f"action_repeat must be >= 1 step, got {action_repeat}")
    if actions == ACTIONS_AUTO:
        actions = "targets" if predictor == PREDICTOR_NONE else "top"
    check_actions(actions, predictor != PREDICTOR_NONE)
    if vec_env not in ("auto", "dummy", "subproc"):
        raise ValueError(f"unknown vec_env {vec_env!r}; expected 'auto', 'dummy' or 'subproc'")
    if predictor != PREDICTOR_NONE and predictor not in register_predictors():
        raise ValueError(
            f"unknown predictor {predictor!r}; expected {PREDICTOR_NONE!r} or one of "
            f"{register_predictors()}"
        )
    if env_id not in gym.registry:
        raise ValueError(f"unknown env id {env_id!r}; registered reach-envs ids: {_reach_ids()}")
    key = algo.lower()
    cls = algo_class(key)
    if env_kwargs is None:  # reach-envs scenes: the flat Box observation (same values)
        env_kwargs = {"flatten": True} if env_id in _reach_ids() else {}
    env_kwargs = dict(env_kwargs)
    probe = gym.make(env_id, **env_kwargs)
    try:
        check_algo_fits(key, probe.action_space)
        sensor = getattr(getattr(probe.unwrapped, "sensor", None), "name", None)
    finally:
        probe.close()

    run_dir = Path(out)
    run_dir.mkdir(parents=True, exist_ok=True)
    pred_info: dict[str, Any] = {"name": PREDICTOR_NONE, "config": None, "checkpoint": None}
    if predictor != PREDICTOR_NONE:
        pred = fit_predictor(
            env_id,
            predictor,
            predictor_config,
            n_per_class=predictor_n_per_class,
            seed=predictor_seed,
            sensor=sensor,
        )
        pred.save(run_dir / PREDICTOR_FILE)
        pred_info = {
            "name": predictor,
            "config": pred.config.to_dict(),
            "checkpoint": PREDICTOR_FILE,
            "train_data": {"n_per_class": predictor_n_per_class, "seed": predictor_seed},
            "sensor": sensor,
        }
    top = TOP_HYPERPARAMS.get(key, {}) if actions == "top" else {}
    hp = {**DEFAULT_HYPERPARAMS[key], **top, **dict(hyperparams or {})}
    cfg: dict[str, Any] = {
        "format": RUN_FORMAT,
        "version": RUN_VERSION,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "predictor": pred_info,
        "algo": key,
        "hyperparams": hp,
        "steps": int(steps),
        "n_envs": int(n_envs),
        "seed": int(seed),
        "action_repeat": int(action_repeat),
        "actions": actions,
        "versions": {**package_versions(), **_rl_versions()},
    }
    factory = _stack_factory(cfg, run_dir)
    reference = factory()
    try:
        cfg["env_spec"] = spec_record(reference)
        cfg["observation_shape"] = list(reference.observation_space.shape or ())
    finally:
        reference.close()
    _write_json(run_dir / CONFIG_FILE, cfg)

    torch.set_num_threads(1)
    use_subproc = vec_env == "subproc" or (vec_env == "auto" and n_envs > 1)
    venv = make_vec_env(
        factory,
        n_envs=n_envs,
        seed=seed,
        vec_env_cls=SubprocVecEnv if use_subproc else DummyVecEnv,
        monitor_dir=str(run_dir / "monitor"),
    )
    callbacks = []
    eval_venv = None
    if eval_freq > 0:
        eval_venv = make_vec_env(factory, n_envs=1, seed=TUNE_SEED_BASE - 1000 + seed)
        callbacks.append(
            EvalCallback(
                eval_venv,
                n_eval_episodes=eval_episodes,
                eval_freq=max(1, eval_freq // n_envs),
                best_model_save_path=str(run_dir / "best"),
                log_path=str(run_dir / "eval"),
                deterministic=True,
                verbose=verbose,
            )
        )
    if max_wall_s is not None:
        callbacks.append(_wall_clock_stop(float(max_wall_s)))
    if checkpoint_freq > 0:
        callbacks.append(
            CheckpointCallback(
                save_freq=max(1, checkpoint_freq // n_envs),
                save_path=str(run_dir / "checkpoints"),
                name_prefix="model",
            )
        )
    try:
        model = cls(
            "MlpPolicy",
            venv,
            seed=seed,
            verbose=verbose,
            tensorboard_log=str(run_dir / "tb"),
            device="cpu",
            **hp,
        )
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            # SubprocVecEnv for training, one in-process env for evaluation: intended
            warnings.filterwarnings("ignore", "Training and eval env are not of the same type")
            model.learn(
                total_timesteps=int(steps),
                callback=CallbackList(callbacks),
                progress_bar=progress_bar,
                tb_log_name=key,
            )
        wall_s = time.perf_counter() - t0
        model.save(run_dir / MODEL_FILE)
    finally:
        venv.close()
        if eval_venv is not None:
            eval_venv.close()
    cfg["train_wall_s"] = wall_s
    cfg["trained_steps"] = int(model.num_timesteps)
    cfg["max_wall_s"] = max_wall_s
    cfg["train_steps_per_s"] = model.num_timesteps / max(wall_s, 1e-9)
    _write_json(run_dir / CONFIG_FILE, cfg)
    return run_dir


def _wall_clock_stop(max_wall_s: float) -> Any:
    """An SB3 callback ending training after `max_wall_s` seconds."""
    from stable_baselines3.common.callbacks import BaseCallback

    class WallClockStop(BaseCallback):
        def _on_training_start(self) -> None:
            self.t0 = time.perf_counter()

        def _on_step(self) -> bool:
            return time.perf_counter() - self.t0 < max_wall_s

    return WallClockStop()


def _reach_ids() -> list[str]:
    from reach_envs.registration import ENV_IDS

    return list(ENV_IDS)


def _rl_versions() -> dict[str, str]:
    from importlib import metadata

    out = {}
    for dist in ("stable-baselines3", "pettingzoo"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _write_json(path: Path, obj: Any) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(obj, indent=2, sort_keys=True, default=_json_safe))
    os.replace(tmp, path)


# ---------------------------------------------------------------------------------------------
# run folders
# ---------------------------------------------------------------------------------------------
_REQUIRED_KEYS = ("env_id", "env_kwargs", "predictor", "algo", "seed", "env_spec")


def read_run_config(run_dir: str | os.PathLike[str]) -> dict[str, Any]:
    """The run folder's ``config.json``; `RunFolderError` naming the file and the fix."""
    run_dir = Path(run_dir)
    fix = f"re-create it with `reach-envs train ... --out {run_dir}`"
    if not run_dir.is_dir():
        raise RunFolderError(f"{run_dir}: no such run folder; {fix}")
    path = run_dir / CONFIG_FILE
    if not path.is_file():
        raise RunFolderError(f"{path}: missing; this is not a complete run folder ({fix})")
    try:
        cfg = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise RunFolderError(f"{path}: corrupted JSON ({exc}); {fix}") from exc
    if not isinstance(cfg, dict) or cfg.get("format") != RUN_FORMAT:
        raise RunFolderError(
            f"{path}: not a reach-envs RL run config (format {RUN_FORMAT!r}); {fix}"
        )
    missing = [k for k in _REQUIRED_KEYS if k not in cfg]
    if missing:
        raise RunFolderError(f"{path}: missing keys {missing}; {fix}")
    if cfg.get("version") != RUN_VERSION:
        raise RunFolderError(
            f"{path}: run format v{cfg.get('version')!r}, this package reads v{RUN_VERSION}; {fix}"
        )
    ckpt = cfg["predictor"].get("checkpoint")
    if ckpt is not None and not (run_dir / ckpt).is_file():
        raise RunFolderError(f"{run_dir / ckpt}: predictor checkpoint missing; {fix}")
    return cfg


def rebuild_env(run_dir: str | os.PathLike[str], *, check: bool = True) -> Any:
    """The run folder's env stack, rebuilt; with `check`, its `spec_record` must equal the one
    stored at training time (else `RunFolderError` naming what differs)."""
    run_dir = Path(run_dir)
    cfg = read_run_config(run_dir)
    env = _stack_factory(cfg, run_dir)()
    if check:
        now, then = spec_record(env), cfg["env_spec"]
        if now != then:
            env.close()
            diff = sorted(k for k in set(now) | set(then) if now.get(k) != then.get(k))
            raise RunFolderError(
                f"{run_dir / CONFIG_FILE}: the rebuilt env stack differs from the recorded one in "
                f"{diff} (recorded {[then.get(k) for k in diff]}, "
                f"rebuilt {[now.get(k) for k in diff]}); "
                "the package changed since training: retrain or install the recorded versions "
                f"{cfg.get('versions')}"
            )
    return env


def load_model(run_dir: str | os.PathLike[str], cfg: Mapping[str, Any] | None = None) -> Any:
    """The run folder's ``model.zip``; `RunFolderError` when it is missing or unreadable."""
    run_dir = Path(run_dir)
    cfg = cfg or read_run_config(run_dir)
    path = run_dir / MODEL_FILE
    fix = f"re-run `reach-envs train ... --out {run_dir}` (or copy a checkpoint to {path})"
    if not path.is_file():
        raise RunFolderError(f"{path}: missing (training did not finish?); {fix}")
    try:
        return algo_class(cfg["algo"]).load(path, device="cpu")
    except (zipfile.BadZipFile, EOFError, KeyError, ValueError, RuntimeError, OSError) as exc:
        raise RunFolderError(
            f"{path}: corrupted or not an SB3 {cfg['algo']} model ({exc}); {fix}"
        ) from exc


# ---------------------------------------------------------------------------------------------
# evaluate
# ---------------------------------------------------------------------------------------------
def bootstrap_ci(
    x: Sequence[float] | np.ndarray, *, n_boot: int = 2000, level: float = 0.95, seed: int = 0
) -> dict[str, float]:
    """Mean with a percentile-bootstrap confidence interval (rliable-style); NaNs dropped."""
    a = np.asarray(x, dtype=np.float64)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"mean": math.nan, "lo": math.nan, "hi": math.nan, "n": 0}
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, a.size, size=(n_boot, a.size))].mean(axis=1)
    q = (1.0 - level) / 2.0
    return {
        "mean": float(a.mean()),
        "lo": float(np.quantile(means, q)),
        "hi": float(np.quantile(means, 1.0 - q)),
        "n": int(a.size),
    }


def run_episodes(
    env: Any,
    policy: Callable[[Any, dict[str, Any]], int],
    seeds: Sequence[int],
    reset_policy: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, np.ndarray]:
    """Roll out `policy(obs, info) -> action` for one episode per env seed; per-episode arrays of
    return, correctness, decision time (s; NaN without a commit), decision fraction, conflict,
    tolerance-index proxy and whether any commit was made."""
    rows: dict[str, list[float]] = {k: [] for k in METRICS}
    for s in seeds:
        obs, info = env.reset(seed=int(s))
        if reset_policy is not None:
            reset_policy(info)
        ret, done = 0.0, False
        while not done:
            obs, r, term, trunc, info = env.step(policy(obs, info))
            ret += float(r)
            done = term or trunc
        dt = float(info["decision_time_s"])  # reach-envs: -1.0 = no commit (older: NaN)
        if "commitment" in info:
            committed = int(info["commitment"]) >= 0
        else:
            committed = bool(np.isfinite(dt) and dt >= 0)
        rows["reward"].append(ret)
        rows["accuracy"].append(float(bool(info["correct"])))
        rows["decision_time_s"].append(dt if committed else math.nan)
        rows["decision_fraction"].append(
            float(info["decision_fraction"]) if committed else math.nan
        )
        rows["conflict_rate"].append(float(bool(info["conflict"])))
        rows["ti"].append(float(info["ti"]))
        rows["commit_rate"].append(float(committed))
    return {k: np.asarray(v) for k, v in rows.items()}


def summarize(rows: Mapping[str, np.ndarray], seed: int = 0) -> dict[str, dict[str, float]]:
    """`bootstrap_ci` of every metric in `rows`."""
    return {k: bootstrap_ci(v, seed=seed) for k, v in rows.items()}


def tune_threshold_rule(
    env: Any,
    predictor_path: str | os.PathLike[str],
    seeds: Sequence[int],
    thresholds: Sequence[float] = THRESHOLDS,
    min_fractions: Sequence[float] = MIN_FRACTIONS,
) -> tuple[dict[str, float], list[dict[str, float]]]:
    """The `ThresholdCommit` rule (threshold, min_fraction) with the highest mean return over the
    training-seed episodes `seeds`; returns (best, every grid point's mean return)."""
    grid = []
    for th in thresholds:
        for mf in min_fractions:
            rows = _threshold_rows(env, predictor_path, seeds, th, mf)
            grid.append(
                {"threshold": th, "min_fraction": mf, "reward": float(rows["reward"].mean())}
            )
    best = max(grid, key=lambda g: g["reward"])
    return best, grid


def _threshold_rows(
    env: Any, predictor_path: str | os.PathLike[str], seeds: Sequence[int], th: float, mf: float
) -> dict[str, np.ndarray]:
    from baselines.io import load_predictor
    from baselines.wrappers import ThresholdCommit

    register_predictors()
    rule = ThresholdCommit(load_predictor(Path(predictor_path)), threshold=th, min_fraction=mf)
    return run_episodes(env, rule, seeds, reset_policy=rule.reset)


def evaluate(
    run_dir: str | os.PathLike[str],
    episodes: int = 500,
    seed: int = 0,
    *,
    tune_episodes: int = 100,
    thresholds: Sequence[float] = THRESHOLDS,
    min_fractions: Sequence[float] = MIN_FRACTIONS,
    plot: bool = True,
) -> dict[str, Any]:
    """Score the run's policy on `episodes` test episodes next to the best threshold rule for the
    same predictor (tuned on `tune_episodes` training-seed episodes) and the oracle; writes
    ``summary.json`` (and ``summary.png``) into the run folder and returns the summary.

    The policy is scored twice on the same episodes (rows of `SUMMARY_ROWS`): ``policy`` takes
    its most probable action (SB3's ``deterministic=True``), ``policy_sampled`` samples its
    actions (seeded by `seed`) as during training. ``<row>_beats_rule`` /
    ``rule_beats_<row>`` say whether the reward CIs are apart.

    Every metric comes with a 95 % bootstrap CI: ``reward`` (mean return), ``accuracy``,
    ``decision_time_s`` and ``decision_fraction`` (episodes with a commitment), ``conflict_rate``,
    ``ti`` (tolerance-index proxy, MEDIRL Eq. 12) and ``commit_rate``.
    """
    import torch

    run_dir = Path(run_dir)
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    cfg = read_run_config(run_dir)
    model = load_model(run_dir, cfg)
    torch.set_num_threads(1)
    env = rebuild_env(run_dir)
    test_seeds = [TEST_SEED_BASE + seed * 100_000 + i for i in range(episodes)]
    tune_seeds = [TUNE_SEED_BASE + i for i in range(tune_episodes)]
    t0 = time.perf_counter()
    try:

        def act(obs: Any, info: dict[str, Any]) -> int:
            a, _ = model.predict(obs, deterministic=True)
            return int(a)

        def sample(obs: Any, info: dict[str, Any]) -> int:
            a, _ = model.predict(obs, deterministic=False)
            return int(a)

        policy_rows = run_episodes(env, act, test_seeds)
        torch.manual_seed(seed)  # the sampled actions are reproducible
        sampled_rows = run_episodes(env, sample, test_seeds)
    finally:
        env.close()

    base = gym.make(cfg["env_id"], **cfg["env_kwargs"])
    # the threshold rule reads obs["elapsed"] (min_fraction): the same env with Dict observations
    rule_env = (
        gym.make(cfg["env_id"], **{**cfg["env_kwargs"], "flatten": False})
        if cfg["predictor"]["checkpoint"] is not None
        else None
    )
    out: dict[str, Any] = {
        "run_dir": str(run_dir),
        "env_id": cfg["env_id"],
        "algo": cfg["algo"],
        "predictor": cfg["predictor"]["name"],
        "episodes": episodes,
        "test_seeds": f"{test_seeds[0]}..{test_seeds[-1]}",
        "policy": summarize(policy_rows, seed),
        "policy_sampled": summarize(sampled_rows, seed),
    }
    try:
        ckpt = cfg["predictor"]["checkpoint"]
        if ckpt is not None:
            best, grid = tune_threshold_rule(
                rule_env, run_dir / ckpt, tune_seeds, thresholds, min_fractions
            )
            rule_rows = _threshold_rows(
                rule_env, run_dir / ckpt, test_seeds, best["threshold"], best["min_fraction"]
            )
            out["threshold_rule"] = {
                **summarize(rule_rows, seed),
                "threshold": best["threshold"],
                "min_fraction": best["min_fraction"],
                "tuned_on": f"env seeds {tune_seeds[0]}..{tune_seeds[-1]} (training seeds)",
                "grid": grid,
            }
        oracle = base.unwrapped
        out["oracle"] = summarize(
            run_episodes(base, lambda o, i: oracle.oracle_action(), test_seeds), seed
        )
    finally:
        base.close()
        if rule_env is not None:
            rule_env.close()
    out["eval_wall_s"] = time.perf_counter() - t0
    if "threshold_rule" in out:
        r = out["threshold_rule"]["reward"]
        for name in ("policy", "policy_sampled"):
            p = out[name]["reward"]
            out[f"{name}_beats_rule"] = bool(p["lo"] > r["hi"])
            out[f"rule_beats_{name}"] = bool(r["lo"] > p["hi"])
    _write_json(run_dir / SUMMARY_FILE, out)
    if plot:
        out["plot"] = str(plot_summary(out, run_dir / PLOT_FILE))
    return out


def plot_summary(summary: Mapping[str, Any], path: str | os.PathLike[str]) -> Path:
    """Bar plot of mean reward and decision time (s) with 95 % CIs for every evaluated policy."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [n for n in SUMMARY_ROWS if n in summary]
    algo = summary.get("algo", "RL")
    labels = {"policy": f"{algo}\n(argmax)", "policy_sampled": f"{algo}\n(sampled)",
              "threshold_rule": "threshold\nrule"}  # fmt: skip
    fig, axes = plt.subplots(1, 2, figsize=(9.5, 3.4))
    for ax, metric, title in zip(
        axes, ("reward", "decision_time_s"), ("mean reward", "decision time (s)"), strict=True
    ):
        m = np.array([summary[n][metric]["mean"] for n in names])
        lo = np.array([summary[n][metric]["lo"] for n in names])
        hi = np.array([summary[n][metric]["hi"] for n in names])
        ax.bar(range(len(names)), m, yerr=[m - lo, hi - m], capsize=4, color="C0")
        ax.set_xticks(range(len(names)), [labels.get(n, n) for n in names])
        ax.set_title(title)
    fig.suptitle(
        f"{summary.get('env_id', '')}: {summary.get('episodes', '')} test episodes, 95 % CI"
    )
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ---------------------------------------------------------------------------------------------
# CLI pieces (wired into `reach-envs` by leaderboard/cli.py)
# ---------------------------------------------------------------------------------------------
def parse_key_value(text: str) -> tuple[str, Any]:
    """A ``KEY=VALUE`` command-line option: the value as JSON when it parses, else as text."""
    if "=" not in text:
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE, got {text!r}")
    k, v = text.split("=", 1)
    try:
        return k, json.loads(v)
    except json.JSONDecodeError:
        return k, v


def add_train_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``reach-envs train`` (see `train`)."""
    p.add_argument("--env", required=True, help="env id, e.g. ReachEnvs/Handover-v0")
    p.add_argument("--algo", default="ppo", help=f"one of {sorted(ALGOS)}")
    p.add_argument("--predictor", default="pft", help="registered predictor name or 'none'")
    p.add_argument("--steps", type=int, default=200_000, help="total env steps")
    p.add_argument("--out", type=Path, required=True, help="run folder")
    p.add_argument("--n-envs", type=int, default=1, help="parallel envs (processes)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--eval-freq", type=int, default=10_000, help="env steps between evaluations")
    p.add_argument("--checkpoint-freq", type=int, default=50_000)
    p.add_argument("--predictor-n-per-class", type=int, default=10)
    p.add_argument("--max-wall-s", type=float, default=None, help="stop training after N s")
    p.add_argument("--action-repeat", type=int, default=1, help="env steps per decision")
    p.add_argument(
        "--actions", choices=(ACTIONS_AUTO, *ACTION_MODES), default=ACTIONS_AUTO,
        help="targets: the env's wait/commit-to-k; top: wait/commit to the belief's top "
        "target; auto (default): top with a predictor, else targets",
    )  # fmt: skip
    p.add_argument(
        "--hp", type=parse_key_value, action="append", default=[], metavar="KEY=VALUE",
        help="algorithm hyperparameter (JSON value), repeatable",
    )  # fmt: skip
    p.add_argument(
        "--env-kwarg", type=parse_key_value, action="append", default=[], metavar="KEY=VALUE",
        help="gym.make kwarg (JSON value), repeatable",
    )  # fmt: skip
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run_train(args: argparse.Namespace) -> int:
    """``reach-envs train``: train and print the run folder."""
    run = train(
        args.env,
        algo=args.algo,
        predictor=args.predictor,
        steps=args.steps,
        out=args.out,
        n_envs=args.n_envs,
        seed=args.seed,
        env_kwargs=dict(args.env_kwarg) or None,
        hyperparams=dict(args.hp) or None,
        predictor_n_per_class=args.predictor_n_per_class,
        eval_freq=args.eval_freq,
        checkpoint_freq=args.checkpoint_freq,
        max_wall_s=args.max_wall_s,
        action_repeat=args.action_repeat,
        actions=args.actions,
        progress_bar=not args.no_progress,
    )
    print(f"wrote {run}")
    return 0


def add_evaluate_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``reach-envs evaluate`` (see `evaluate`)."""
    p.add_argument("run_dir", type=Path, help="a run folder written by `reach-envs train`")
    p.add_argument("--episodes", type=int, default=500, help="test episodes")
    p.add_argument("--seed", type=int, default=0, help="test-seed block and bootstrap seed")
    p.add_argument("--tune-episodes", type=int, default=100, help="threshold-tuning episodes")


def run_evaluate(args: argparse.Namespace) -> int:
    """``reach-envs evaluate``: print the summary table."""
    s = evaluate(
        args.run_dir, episodes=args.episodes, seed=args.seed, tune_episodes=args.tune_episodes
    )
    print(format_summary(s))
    return 0


def format_summary(s: Mapping[str, Any]) -> str:
    """A plain-text table of an `evaluate` summary."""
    names = [n for n in SUMMARY_ROWS if n in s]
    lines = [f"{s['env_id']}  {s['episodes']} test episodes  (mean [95 % CI])"]
    lines.append(f"{'metric':18s}" + "".join(f"{n:>28s}" for n in names))
    for m in METRICS:
        cells = "".join(
            f"{s[n][m]['mean']:>10.3f} [{s[n][m]['lo']:.3f}, {s[n][m]['hi']:.3f}]".rjust(28)
            for n in names
        )
        lines.append(f"{m:18s}{cells}")
    if "threshold_rule" in s:
        tr = s["threshold_rule"]
        lines.append(
            f"threshold rule: threshold {tr['threshold']}, min_fraction {tr['min_fraction']}"
        )
    return "\n".join(lines)


def train_cli(argv: Sequence[str] | None = None) -> int:
    """Stand-alone ``train`` entry (``python -m baselines.rl train ...``)."""
    p = argparse.ArgumentParser(prog="reach-envs train")
    add_train_arguments(p)
    return run_train(p.parse_args(argv))


def evaluate_cli(argv: Sequence[str] | None = None) -> int:
    """Stand-alone ``evaluate`` entry."""
    p = argparse.ArgumentParser(prog="reach-envs evaluate")
    add_evaluate_arguments(p)
    return run_evaluate(p.parse_args(argv))


if __name__ == "__main__":  # pragma: no cover
    import sys

    cmd, rest = (sys.argv[1], sys.argv[2:]) if len(sys.argv) > 1 else ("", [])
    if cmd not in ("train", "evaluate"):
        raise SystemExit("usage: python -m baselines.rl {train,evaluate} ...")
    raise SystemExit(train_cli(rest) if cmd == "train" else evaluate_cli(rest))


__all__ = [
    "ACTION_MODES",
    "ALGOS",
    "RunFolderError",
    "add_evaluate_arguments",
    "add_train_arguments",
    "algos_for",
    "bootstrap_ci",
    "check_algo_fits",
    "evaluate",
    "evaluate_cli",
    "fit_predictor",
    "format_summary",
    "make_env_stack",
    "read_run_config",
    "rebuild_env",
    "run_evaluate",
    "run_train",
    "spec_record",
    "train",
    "train_cli",
]
