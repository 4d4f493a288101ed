"""Run folders: what `train` writes, what `evaluate` reads, and their records.

A *run folder* holds everything `evaluate` needs to rebuild the exact env stack and score the
policy:

- ``model.zip`` — the trained SB3 model (``best/``, ``checkpoints/``, ``eval/`` and ``tb/`` hold
  the periodic evaluation, checkpoints and TensorBoard logs);
- ``config.json`` — env id and kwargs, predictor name/config/checkpoint, algorithm and
  hyperparameters, seeds, package versions, and the env spec with its wrapper stack
  (`spec_record`);
- ``predictor.npz`` — the fitted predictor (`baselines.io`), when one is used;
- ``summary.json`` and ``summary.png`` — written by `evaluate`.

A run folder is code: SB3's ``model.zip`` holds cloudpickled objects that run when SB3 loads it.
`load_model` therefore takes the safe path by default (`load_policy`): a model for acting is
rebuilt from ``config.json`` (the algorithm, the hyperparameters that shape its policy, the
rebuilt env stack; training's own, such as buffer sizes, are not restored) and only the weights
are read, ``policy.pth`` (the run folder's, else the member of ``model.zip``) through
``torch.load(weights_only=True)``; SB3's full load (``safe=False``) warns
(`RunFolderCodeWarning`). Load the full model only from run folders you trust.

Episodes and seeds: RL training uses env seeds ``seed .. seed + n_envs - 1`` (every later reach
comes from those RNG streams); the predictor is fitted on ``synthesize(layout, seed=
predictor_seed)``; the threshold rule is tuned on env seeds ``TUNE_SEED_BASE + i``; test episodes
use env seeds ``TEST_SEED_BASE + 100_000 * seed + i``. The three ranges never overlap.
"""

from __future__ import annotations

import inspect
import io
import itertools
import json
import os
import pickle
import warnings
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

from baselines.rl.algos import algo_class
from baselines.rl.stack import stack_factory
from human_models.errors import RecordedDataError
from human_models.fileio import (
    BoundedReadError,
    atomic_write,
    check_size,
    confined,
    loads_bounded,
    read_json_bounded,
    to_jsonable,
)

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

CONFIG_FILE = "config.json"
MODEL_FILE = "model.zip"
PREDICTOR_FILE = "predictor.npz"
SUMMARY_FILE = "summary.json"
PLOT_FILE = "summary.png"
#: the policy weights (a torch state dict); also a member of SB3's ``model.zip``
POLICY_FILE = "policy.pth"
RUN_FORMAT = "reach-envs/rl-run"
RUN_VERSION = 1
#: largest ``config.json`` (and ``model.zip``'s ``data``) read from a run folder, bytes
MAX_CONFIG_BYTES = 1 << 20
#: largest weights or checkpoint file read from a run folder, bytes (the parameters of an
#: SB3 MLP policy and of the shipped predictors are a few MiB)
MAX_RUN_FILE_BYTES = 256 << 20
#: most parameters of a policy network rebuilt from a run folder's hyperparameters
MAX_POLICY_PARAMS = 20_000_000
#: the recorded hyperparameters that shape an SB3 policy network (all others are training's)
POLICY_HYPER = ("policy_kwargs", "use_sde")
#: the replay buffer of a policy rebuilt for acting (off-policy algorithms; never filled)
MIN_BUFFER: dict[str, Any] = {"buffer_size": 1}
#: Env-seed offsets of threshold tuning and test episodes (far from the training seeds).
TUNE_SEED_BASE = 500_000
TEST_SEED_BASE = 1_000_000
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
_REQUIRED_KEYS = ("env_id", "env_kwargs", "predictor", "algo", "seed", "env_spec")


class RunFolderError(ValueError):
    """A run folder is missing, incomplete or corrupted."""


class RunFolderCodeWarning(UserWarning):
    """A run folder's ``model.zip`` is being unpickled: it runs whatever code it holds."""


#: what every full load of a ``model.zip`` says
CODE_WARNING = (
    "{path}: loading an SB3 model.zip unpickles (cloudpickle) and so runs the code it holds; "
    "a run folder is code: load it only if you trust where it came from, else use the safe path "
    "(load_model(..., safe=True) / load_policy: weights only)"
)


def _predictor_or_repr(value: Any) -> Any:
    from baselines.base import Predictor

    if isinstance(value, Predictor):
        return {"predictor": value.name, "config": value.config.to_dict()}
    return repr(value)


def jsonable(value: Any) -> Any:
    """`value` as plain JSON types; a predictor becomes its name and config, any other object
    its ``repr``."""
    return to_jsonable(value, fallback=_predictor_or_repr)


def write_record(path: Path, record: Mapping[str, Any]) -> None:
    """Write `record` as indented, key-sorted JSON to `path`, atomically."""
    atomic_write(path, json.dumps(jsonable(record), indent=2, sort_keys=True))


def spec_record(env: gym.Env) -> dict[str, Any]:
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
        "kwargs": jsonable(spec.kwargs),
        "max_episode_steps": spec.max_episode_steps,
        "additional_wrappers": [
            {"name": w.name, "entry_point": w.entry_point, "kwargs": jsonable(w.kwargs or {})}
            for w in spec.additional_wrappers
        ],
        "to_json": as_json,
    }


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
        cfg = read_json_bounded(path, MAX_CONFIG_BYTES, fix)
    except BoundedReadError as exc:
        raise RunFolderError(str(exc)) from None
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
    ckpt = cfg["predictor"].get("checkpoint") if isinstance(cfg["predictor"], dict) else None
    if ckpt is not None:
        try:
            ckpt_path = confined(run_dir, str(ckpt), fix)
            if not ckpt_path.is_file():
                raise RunFolderError(f"{run_dir / ckpt}: predictor checkpoint missing; {fix}")
            check_size(ckpt_path, MAX_RUN_FILE_BYTES, fix)
            if ckpt_path.suffix == ".npz":  # what its members inflate to, from the zip directory
                from human_models.recorded.npz import check_npz_size

                check_npz_size(ckpt_path, MAX_RUN_FILE_BYTES)
        except (BoundedReadError, RecordedDataError) as exc:
            raise RunFolderError(str(exc)) from None
    return cfg


#: spec keys that may differ when `evaluate` is told so (``allow_time_limit_change``): the
#: TimeLimit a scene registers, which cuts no episode of the env (its reset refuses one that
#: would be cut)
TIME_LIMIT_KEYS: tuple[str, ...] = ("max_episode_steps",)


def spec_change(run_dir: str | os.PathLike[str]) -> dict[str, list[Any]]:
    """``{key: [recorded, rebuilt]}`` for each key of the run's env spec that differs now."""
    cfg = read_run_config(run_dir)
    env = stack_factory(cfg, Path(run_dir))()
    try:
        now, then = spec_record(env), cfg["env_spec"]
    finally:
        env.close()
    return {
        k: [then.get(k), now.get(k)]
        for k in sorted(set(now) | set(then))
        if now.get(k) != then.get(k)
    }


def rebuild_env(run_dir: str | os.PathLike[str], *, check: bool = True) -> gym.Env:
    """The run folder's env stack, rebuilt; with `check`, its `spec_record` must equal the one
    stored at training time (else `RunFolderError` naming what differs)."""
    run_dir = Path(run_dir)
    cfg = read_run_config(run_dir)
    env = stack_factory(cfg, run_dir)()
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


def load_model(
    run_dir: str | os.PathLike[str],
    cfg: Mapping[str, Any] | None = None,
    *,
    safe: bool = True,
    check: bool = True,
) -> BaseAlgorithm:
    """The run folder's policy as an SB3 model: with `safe`, weights only (`load_policy`), else
    SB3's full load of ``model.zip`` (runs its pickled code; warns `RunFolderCodeWarning`).
    `RunFolderError` when it is missing or unreadable. `cfg`: the run config when already
    read; `check`: the rebuilt env spec must be the recorded one (`rebuild_env`)."""
    run_dir = Path(run_dir)
    cfg = cfg or read_run_config(run_dir)
    if safe:
        return load_policy(run_dir, cfg, check=check)
    path = run_dir / MODEL_FILE
    fix = f"re-run `reach-envs train ... --out {run_dir}` (or copy a checkpoint to {path})"
    if not path.is_file():
        raise RunFolderError(f"{path}: missing (training did not finish?); {fix}")
    warnings.warn(CODE_WARNING.format(path=path), RunFolderCodeWarning, stacklevel=2)
    try:
        return algo_class(cfg["algo"]).load(path, device="cpu")
    except (zipfile.BadZipFile, EOFError, KeyError, ValueError, RuntimeError, OSError) as exc:
        raise RunFolderError(
            f"{path}: corrupted or not an SB3 {cfg['algo']} model ({exc}); {fix}"
        ) from exc


def _member(zf: zipfile.ZipFile, name: str, cap: int, fix: str) -> bytes:
    """Member `name` of `zf`, its declared size checked against `cap` bytes first."""
    size = zf.getinfo(name).file_size
    if size > cap:
        raise BoundedReadError(f"{name}: {size} bytes, more than the {cap}-byte limit; {fix}")
    return zf.read(name)


def _policy_bytes(run_dir: Path) -> tuple[bytes, dict[str, Any]]:
    """The bytes of ``policy.pth`` (the run folder's, else ``model.zip``'s) and the plain JSON
    values of ``model.zip``'s ``data`` (nothing pickled is read); every size checked against
    `MAX_RUN_FILE_BYTES` before it is read."""
    zpath, own = run_dir / MODEL_FILE, run_dir / POLICY_FILE
    fix = f"re-run `reach-envs train ... --out {run_dir}` (or copy a checkpoint to {zpath})"
    if not zpath.is_file() and not own.is_file():
        raise RunFolderError(f"{zpath}: missing (training did not finish?); {fix}")
    data: dict[str, Any] = {}
    try:
        if zpath.is_file():
            check_size(zpath, MAX_RUN_FILE_BYTES, fix)
            with zipfile.ZipFile(zpath) as zf:
                raw = {}
                if "data" in zf.namelist():
                    raw = loads_bounded(_member(zf, "data", MAX_CONFIG_BYTES, fix), "data", fix)
                data = {k: v for k, v in raw.items() if isinstance(v, int | float)}
                if not own.is_file():
                    return _member(zf, POLICY_FILE, MAX_RUN_FILE_BYTES, fix), data
        check_size(own, MAX_RUN_FILE_BYTES, fix)
        return own.read_bytes(), data
    except BoundedReadError as exc:
        raise RunFolderError(str(exc)) from None
    except (zipfile.BadZipFile, KeyError, OSError, ValueError, AttributeError) as exc:
        raise RunFolderError(f"{zpath}: corrupted or not an SB3 model ({exc}); {fix}") from exc


def _widths(net_arch: Any) -> list[list[int]]:
    """The hidden-layer widths of each network an SB3 ``net_arch`` names."""
    if net_arch is None:
        return [[64, 64]]
    if isinstance(net_arch, dict):
        return [list(v) for v in net_arch.values()]
    return [list(net_arch)]


def policy_hyper(hyper: Mapping[str, Any]) -> dict[str, Any]:
    """The hyperparameters a loaded policy is rebuilt with: only those that shape the policy
    network (`POLICY_HYPER`; `_fresh_model` adds a one-transition replay buffer). Buffers, batch
    sizes and schedules matter to training only; taken from a run folder they could make the
    loading process allocate without bound (``buffer_size``) or skip building the policy."""
    return {k: hyper[k] for k in POLICY_HYPER if k in hyper}


def check_policy_size(run_dir: Path, hyper: Mapping[str, Any], env: gym.Env) -> None:
    """Refuse (`RunFolderError`) a policy whose ``policy_kwargs`` (``net_arch``, LSTM width and
    layers) would have more than `MAX_POLICY_PARAMS` parameters, before the model is built in
    this process."""
    kwargs = hyper.get("policy_kwargs") or {}
    kwargs = kwargs if isinstance(kwargs, Mapping) else {}
    arch = kwargs.get("net_arch")
    n_in = int(np.prod(getattr(env.observation_space, "shape", None) or (1,)))
    total = 0
    try:
        lstm, layers = int(kwargs.get("lstm_hidden_size", 0)), int(kwargs.get("n_lstm_layers", 1))
        total += 2 * 4 * lstm * (n_in + lstm + 2) * max(layers, 1)  # actor and critic LSTMs
        n_in = lstm or n_in
        for widths in _widths(arch):
            sizes = [n_in, *(int(w) for w in widths), 64]
            total += sum((a + 1) * b for a, b in itertools.pairwise(sizes))
    except (TypeError, ValueError):
        raise RunFolderError(
            f"{run_dir / CONFIG_FILE}: policy_kwargs {dict(kwargs)!r} does not give integer "
            "layer widths; retrain"
        ) from None
    if total > MAX_POLICY_PARAMS:
        raise RunFolderError(
            f"{run_dir / CONFIG_FILE}: the policy's net_arch has about {total:,} parameters, "
            f"more than the {MAX_POLICY_PARAMS:,} a run folder may ask for; retrain smaller"
        )


def _fresh_model(algo: str, env: gym.Env, hyper: dict[str, Any]) -> BaseAlgorithm:
    """A new SB3 model of `algo` on `env`, with `MIN_BUFFER` where the algorithm has a replay
    buffer."""
    cls = algo_class(algo)
    if "buffer_size" in inspect.signature(cls).parameters:
        hyper = {**hyper, **MIN_BUFFER}
    return cls("MlpPolicy", env, device="cpu", **hyper)


def _read_weights(blob: bytes, run_dir: Path) -> Mapping[str, Any]:
    """The state dict in the bytes `blob`, read with ``torch.load(weights_only=True)``. The
    unpickler of junk bytes raises whatever their opcodes lead to (``IndexError`` and
    ``UnicodeDecodeError`` besides ``UnpicklingError``): each is a `RunFolderError`."""
    import torch

    fix = f"retrain, or copy the policy.pth of the training run into {run_dir}"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # "Detected pickle protocol ..."
            state = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as exc:  # untrusted bytes: any failure of the reader means junk
        raise RunFolderError(
            f"{run_dir / POLICY_FILE}: not a policy's weights; the policy weights do not load "
            f"({type(exc).__name__}: {exc}); {fix}"
        ) from None
    if not isinstance(state, Mapping):
        raise RunFolderError(
            f"{run_dir / POLICY_FILE}: holds a {type(state).__name__}, not a state dict; {fix}"
        )
    return state


def load_policy(
    run_dir: str | os.PathLike[str], cfg: Mapping[str, Any] | None = None, *, check: bool = True
) -> BaseAlgorithm:
    """The run folder's policy without running any of its code: a fresh model of the recorded
    algorithm and hyperparameters on the rebuilt env stack, its weights read with
    ``torch.load(weights_only=True)``. `RunFolderError` when the weights are missing or do not
    fit the rebuilt model."""
    run_dir = Path(run_dir)
    cfg = cfg or read_run_config(run_dir)
    blob, data = _policy_bytes(run_dir)
    state = _read_weights(blob, run_dir)
    try:
        env = rebuild_env(run_dir, check=check)
        hyper = policy_hyper(cfg.get("hyperparams") or {})
        try:
            check_policy_size(run_dir, hyper, env)
        except RunFolderError:
            env.close()
            raise
        model = _fresh_model(cfg["algo"], env, hyper)
        model.policy.load_state_dict(state)
    except RunFolderError:
        raise
    except (RuntimeError, TypeError, ValueError, KeyError, EOFError, pickle.UnpicklingError) as exc:
        raise RunFolderError(
            f"{run_dir}: the policy weights do not load into the model rebuilt from "
            f"{CONFIG_FILE} ({exc}); retrain, or load the full model of a trusted run folder "
            "with load_model(..., safe=False)"
        ) from exc
    for k in ("num_timesteps", "exploration_rate"):  # plain numbers SB3 would restore
        if k in data and hasattr(model, k):
            setattr(model, k, data[k])
    return model
