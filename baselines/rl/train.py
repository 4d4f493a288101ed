"""Training: fit the predictor, build the env stack, train an SB3 policy, write the run folder."""

from __future__ import annotations

import os
import shutil
import tempfile
import time
import warnings
from collections.abc import Callable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from baselines.rl.algos import DEFAULT_HYPERPARAMS, TOP_HYPERPARAMS, algo_class, check_algo_fits
from baselines.rl.checks import check_hyperparams
from baselines.rl.runs import (
    CONFIG_FILE,
    MODEL_FILE,
    PREDICTOR_FILE,
    RUN_FORMAT,
    RUN_VERSION,
    TUNE_SEED_BASE,
    spec_record,
    write_record,
)
from baselines.rl.stack import ACTIONS_AUTO, PREDICTOR_NONE, check_actions, stack_factory

if TYPE_CHECKING:
    from baselines.base import Predictor


def fit_predictor(
    env_id: str,
    name: str,
    config: Mapping[str, Any] | None = None,
    *,
    n_per_class: int = 10,
    seed: int = 0,
    sensor: str | None = None,
) -> Predictor:
    """Predictor `name` fitted on the scene's training reaches: ``synthesize(layout,
    n_per_class, sensor=<the env's sensor>, seed=seed)``."""
    from baselines import make
    from human_models.layouts import get_layout
    from human_models.synthesis import synthesize
    from reach_envs.registration import ENV_LAYOUTS

    if env_id not in ENV_LAYOUTS:
        raise ValueError(
            f"cannot fit a predictor for {env_id!r}: not a reach-envs scene "
            f"({sorted(ENV_LAYOUTS)}); use predictor='none'"
        )
    layout = get_layout(ENV_LAYOUTS[env_id])
    data = synthesize(
        layout, n_per_class=n_per_class, sensor=sensor or layout.default_sensor, seed=seed
    )
    return make(name, **dict(config or {})).fit(data)


def train(
    env_id: str,
    *,
    algo: str = "ppo",
    predictor: str | os.PathLike[str] = "pft",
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
    """Train an SB3 robot policy and write a run folder (`baselines.rl.runs`); returns its path.

    Args:
        env_id: a registered Gymnasium id (``ReachEnvs/...``).
        algo: a key of `ALGOS` that supports the env's action space (else `ValueError`).
        predictor: a registered name (fitted by `fit_predictor`), a checkpoint fitted on the
            scene's layout (`checkpoint_path`), put in the observation with
            `PredictorObservation`; or ``"none"`` for raw observations.
        steps: total env steps of training (summed over the parallel envs).
        out: the run folder, written in a temporary folder moved into place when training ends
            (`staged_folder`: a failed run leaves nothing; files of an existing `out` replaced).
        n_envs: parallel envs (``SubprocVecEnv`` when > 1 and ``vec_env="auto"``).
        seed: seed of the algorithm and of the training envs (seeds ``seed .. seed+n_envs-1``).
        env_kwargs: ``gym.make`` kwargs (default ``{"flatten": True}`` for reach-envs ids).
        predictor_config: predictor config options (`baselines.make`).
        predictor_n_per_class: reaches per motion class of the predictor's training set.
        predictor_seed: seed of the predictor's training set.
        hyperparams: algorithm kwargs overriding `DEFAULT_HYPERPARAMS`.
        eval_freq: periodic evaluation (``EvalCallback``) every `eval_freq` total env steps
            (0 disables it).
        eval_episodes: episodes of each periodic evaluation.
        checkpoint_freq: a checkpoint every `checkpoint_freq` total steps (0 disables it).
        vec_env: ``"auto"``, ``"dummy"`` or ``"subproc"``.
        max_wall_s: stop training after this many seconds of wall time (None: no cap); the
            steps done are ``trained_steps`` in ``config.json``.
        action_repeat: one decision every `action_repeat` env steps (sensor frames).
        actions: ``"targets"`` (the env's actions), ``"top"`` (`BeliefRankActions`; needs a
            predictor; PPO/A2C then default to `TOP_HYPERPARAMS`) or ``"auto"``: ``top`` with a
            predictor, else ``targets``.
        progress_bar: SB3's progress bar.
    """
    if actions == ACTIONS_AUTO:
        actions = "targets" if str(predictor) == PREDICTOR_NONE else "top"
    _check_options(env_id, str(predictor), actions, steps, n_envs, action_repeat, vec_env)
    key = algo.lower()
    check_hyperparams(key, hyperparams)
    env_kwargs, sensor = _env_setup(env_id, env_kwargs, key)
    with staged_folder(Path(out)) as run_dir:
        fit = (predictor_config, predictor_n_per_class, predictor_seed, sensor)
        pred_info = _fit_and_save_predictor(run_dir, env_id, str(predictor), *fit)
        cfg = _run_config(env_id, env_kwargs, pred_info, key, steps, n_envs, seed, action_repeat)
        cfg.update(hyperparams=_hyperparams(key, actions, hyperparams), actions=actions)
        factory = stack_factory(cfg, run_dir)
        cfg.update(_stack_record(factory))
        write_record(run_dir / CONFIG_FILE, cfg)
        limits = (eval_freq, eval_episodes, checkpoint_freq, max_wall_s, progress_bar, verbose)
        cfg.update(_learn(cfg, factory, run_dir, vec_env, *limits))
        write_record(run_dir / CONFIG_FILE, cfg)
    return Path(out)


@contextmanager
def staged_folder(out: Path) -> Iterator[Path]:
    """A temporary folder beside `out` to write a run into, moved to `out` when the block ends
    (else each entry replaces its namesake in `out`); removed when the block raises."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".tmp", dir=out.parent))
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if not out.exists():
        tmp.rename(out)
        return
    for entry in tmp.iterdir():
        dest = out / entry.name
        if dest.is_dir() and not dest.is_symlink():
            shutil.rmtree(dest)
        os.replace(entry, dest)
    tmp.rmdir()


def _check_options(
    env_id: str,
    predictor: str,
    actions: str,
    steps: int,
    n_envs: int,
    action_repeat: int,
    vec_env: str,
) -> None:
    """`ValueError` for the first of `train`'s arguments that cannot work."""
    import reach_envs  # noqa: F401 - registers the ids
    from baselines import available

    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if n_envs < 1:
        raise ValueError(f"n_envs must be >= 1, got {n_envs}")
    if action_repeat < 1:
        raise ValueError(f"action_repeat must be >= 1 step, got {action_repeat}")
    check_actions(actions, predictor != PREDICTOR_NONE)
    if vec_env not in ("auto", "dummy", "subproc"):
        raise ValueError(f"unknown vec_env {vec_env!r}; expected 'auto', 'dummy' or 'subproc'")
    if predictor != PREDICTOR_NONE and predictor not in available():
        if checkpoint_path(predictor) is None:
            raise ValueError(
                f"unknown predictor {predictor!r}; expected {PREDICTOR_NONE!r}, one of "
                f"{available()}, or a `reach-envs train-predictor` folder (holding "
                f"{PREDICTOR_FILE}) or .npz checkpoint"
            )
    if env_id not in gym.registry:
        raise ValueError(f"unknown env id {env_id!r}; registered reach-envs ids: {_reach_ids()}")


def _hyperparams(algo: str, actions: str, hyperparams: Mapping[str, Any] | None) -> dict[str, Any]:
    """`DEFAULT_HYPERPARAMS` of `algo`, then `TOP_HYPERPARAMS` (with ``actions="top"``), then the
    user's `hyperparams`."""
    top = TOP_HYPERPARAMS.get(algo, {}) if actions == "top" else {}
    return {**DEFAULT_HYPERPARAMS[algo], **top, **dict(hyperparams or {})}


def _env_setup(
    env_id: str, env_kwargs: Mapping[str, Any] | None, algo: str
) -> tuple[dict[str, Any], str | None]:
    """The run's env kwargs (default: ``flatten=True`` for reach-envs ids, the flat ``Box``
    observation with the same values) and its env's sensor (`_probe_sensor`)."""
    if env_kwargs is None:
        env_kwargs = {"flatten": True} if env_id in _reach_ids() else {}
    env_kwargs = dict(env_kwargs)
    return env_kwargs, _probe_sensor(env_id, env_kwargs, algo)


def _probe_sensor(env_id: str, env_kwargs: Mapping[str, Any], algo: str) -> str | None:
    """The env's sensor name (None when it has none), after checking that `algo` is known and
    fits its action space."""
    try:
        probe = gym.make(env_id, **env_kwargs)
    except TypeError as exc:  # an unknown keyword of the env's constructor
        raise ValueError(
            f"gym.make({env_id!r}) does not take env kwargs {sorted(env_kwargs)} (--env-kwarg): "
            f"{exc}"
        ) from exc
    try:
        check_algo_fits(algo, probe.action_space)
        return getattr(getattr(probe.unwrapped, "sensor", None), "name", None)
    finally:
        probe.close()


def _fit_and_save_predictor(
    run_dir: Path,
    env_id: str,
    predictor: str,
    config: Mapping[str, Any] | None,
    n_per_class: int,
    seed: int,
    sensor: str | None,
) -> dict[str, Any]:
    """Fit `predictor` (unless ``"none"``; a checkpoint path is loaded instead), save it into
    the run folder; its config record."""
    if predictor == PREDICTOR_NONE:
        return {"name": PREDICTOR_NONE, "config": None, "checkpoint": None}
    source = checkpoint_path(predictor)
    if source is not None:
        return _copy_checkpoint(run_dir, env_id, source, sensor)
    pred = fit_predictor(
        env_id, predictor, config, n_per_class=n_per_class, seed=seed, sensor=sensor
    )
    pred.save(run_dir / PREDICTOR_FILE)
    return {
        "name": predictor,
        "config": pred.config.to_dict(),
        "checkpoint": PREDICTOR_FILE,
        "train_data": {"n_per_class": n_per_class, "seed": seed},
        "sensor": sensor,
    }


def checkpoint_path(predictor: str | os.PathLike[str]) -> Path | None:
    """The checkpoint file `predictor` names: a `.npz` file, or a folder holding
    ``predictor.npz`` (what ``reach-envs train-predictor --out`` writes); None when it names
    neither."""
    path = Path(predictor)
    if path.is_dir() and (path / PREDICTOR_FILE).is_file():
        return path / PREDICTOR_FILE
    if path.is_file() and path.suffix == ".npz":
        return path
    return None


def _copy_checkpoint(run_dir: Path, env_id: str, source: Path, sensor: str | None) -> dict:
    """Load the checkpoint `source` (fitted on the scene's layout, else `CheckpointError`), copy
    it into the run folder; its config record."""
    from baselines.io import load_predictor
    from human_models.fileio import atomic_write, file_sha256
    from human_models.layouts import get_layout
    from reach_envs.registration import ENV_LAYOUTS

    if env_id not in ENV_LAYOUTS:
        raise ValueError(f"a predictor checkpoint needs a reach-envs scene, not {env_id!r}")
    pred = load_predictor(source, layout=get_layout(ENV_LAYOUTS[env_id]))
    atomic_write(run_dir / PREDICTOR_FILE, source.read_bytes())
    return {
        "name": pred.name,
        "config": pred.config.to_dict(),
        "checkpoint": PREDICTOR_FILE,
        "source": {"path": str(source.resolve()), "sha256": file_sha256(source)},
        "sensor": sensor,
    }


def _stack_record(factory: Callable[[], gym.Env]) -> dict[str, Any]:
    """``env_spec`` (`spec_record`) and ``observation_shape`` of the stack `factory` builds."""
    reference = factory()
    try:
        return {
            "env_spec": spec_record(reference),
            "observation_shape": list(reference.observation_space.shape or ()),
        }
    finally:
        reference.close()


def _run_config(
    env_id: str,
    env_kwargs: dict[str, Any],
    pred_info: dict[str, Any],
    algo: str,
    steps: int,
    n_envs: int,
    seed: int,
    action_repeat: int,
) -> dict[str, Any]:
    """The ``config.json`` record before the hyperparameters, actions and env spec join it."""
    from baselines.io import package_versions

    return {
        "format": RUN_FORMAT,
        "version": RUN_VERSION,
        "env_id": env_id,
        "env_kwargs": env_kwargs,
        "predictor": pred_info,
        "algo": algo,
        "steps": int(steps),
        "n_envs": int(n_envs),
        "seed": int(seed),
        "action_repeat": int(action_repeat),
        "versions": {**package_versions(), **_rl_versions()},
    }


def _learn(
    cfg: Mapping[str, Any],
    factory: Callable[[], gym.Env],
    run_dir: Path,
    vec_env: str,
    eval_freq: int,
    eval_episodes: int,
    checkpoint_freq: int,
    max_wall_s: float | None,
    progress_bar: bool,
    verbose: int,
) -> dict[str, Any]:
    """Train the run's algorithm on `n_envs` copies of the stack and save ``model.zip``; returns
    the training record (``train_wall_s``, ``trained_steps``, ``max_wall_s``,
    ``train_steps_per_s``)."""
    import torch
    from stable_baselines3.common.callbacks import CallbackList
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    from human_models.fileio import atomic_open

    torch.set_num_threads(1)
    n_envs, seed = cfg["n_envs"], cfg["seed"]
    use_subproc = vec_env == "subproc" or (vec_env == "auto" and n_envs > 1)
    venv = make_vec_env(
        factory,
        n_envs=n_envs,
        seed=seed,
        vec_env_cls=SubprocVecEnv if use_subproc else DummyVecEnv,
        monitor_dir=str(run_dir / "monitor"),
    )
    eval_venv = None
    if eval_freq > 0:
        eval_venv = make_vec_env(factory, n_envs=1, seed=TUNE_SEED_BASE - 1000 + seed)
    callbacks = _callbacks(
        run_dir, n_envs, eval_venv, eval_freq, eval_episodes, checkpoint_freq, max_wall_s, verbose
    )
    try:
        model = _make_model(cfg, venv, run_dir, verbose)
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            # SubprocVecEnv for training, one in-process env for evaluation: intended
            warnings.filterwarnings("ignore", "Training and eval env are not of the same type")
            model.learn(
                total_timesteps=int(cfg["steps"]),
                callback=CallbackList(callbacks),
                progress_bar=progress_bar,
                tb_log_name=cfg["algo"],
            )
        wall_s = time.perf_counter() - t0
        with atomic_open(run_dir / MODEL_FILE, "wb") as fh:  # no half-written model
            model.save(fh)
    finally:
        venv.close()
        if eval_venv is not None:
            eval_venv.close()
    return {
        "train_wall_s": wall_s,
        "trained_steps": int(model.num_timesteps),
        "max_wall_s": max_wall_s,
        "train_steps_per_s": model.num_timesteps / max(wall_s, 1e-9),
    }


def _make_model(cfg: Mapping[str, Any], venv: Any, run_dir: Path, verbose: int) -> Any:
    """The run's SB3 model on `venv`; SB3's refusal of a hyperparameter value as `ValueError`."""
    try:
        return algo_class(cfg["algo"])(
            "MlpPolicy",
            venv,
            seed=cfg["seed"],
            verbose=verbose,
            tensorboard_log=str(run_dir / "tb"),
            device="cpu",
            **cfg["hyperparams"],
        )
    except (AssertionError, TypeError) as exc:
        raise ValueError(
            f"{cfg['algo']} refused the hyperparameters {cfg['hyperparams']} (--hp): {exc}"
        ) from exc


def _callbacks(
    run_dir: Path,
    n_envs: int,
    eval_venv: Any,
    eval_freq: int,
    eval_episodes: int,
    checkpoint_freq: int,
    max_wall_s: float | None,
    verbose: int,
) -> list[Any]:
    """SB3 callbacks: periodic evaluation (with `eval_venv`), the wall-clock stop, checkpoints."""
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback

    callbacks: list[Any] = []
    if eval_venv is not None:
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
    return callbacks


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
