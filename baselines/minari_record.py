"""Minari datasets of the envs: a robot policy's episodes, recorded as the env sees them.

`record_dataset` plays a policy (`POLICIES`) for N episodes and writes them as a Minari dataset
(`minari.create_dataset_from_buffers`, stored where Minari keeps datasets:
``$MINARI_DATASETS_PATH`` or ``~/.minari/datasets``). The policies:

- ``oracle``, ``wait``, ``random``: the scripted references (`reach_envs.policies`);
- ``threshold``: `ThresholdCommit` over a predictor, either a registered name (fitted on
  synthesized reaches of the env's layout with the env's sensor when it needs fitting) or a
  checkpoint (``reach-envs train-predictor``'s ``predictor.npz``);
- ``run``: a trained run folder's policy (``reach-envs train``; weights only,
  `baselines.rl.runs.load_policy`, SB3's most probable action) acting in its rebuilt stack.

Whatever wrappers the policy acts through, the dataset holds the env's own observations,
actions, rewards and infos (`reach_envs.recording.StepRecorder` under the stack), and its
``env_spec`` is the ``gym.make`` env's, so ``recover_environment()`` rebuilds that env. Episode
i uses env seed ``seed + i`` (stored with it): resetting the recovered env with it and replaying
the recorded actions gives the recorded episode again. The metadata's ``algorithm_name`` names
the policy; ``reach_envs`` holds the policy, the predictor (name, config, checkpoint or fit
data), the run folder (path, algorithm, predictor, training steps), the env id and kwargs and
the seeds.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import gymnasium as gym

from human_models.fileio import to_jsonable
from human_models.version import UNKNOWN, distribution_version
from reach_envs.policies import SCRIPTED_POLICIES, Policy, ScriptedPolicy
from reach_envs.recording import Episode, StepRecorder, run_episode, under_stack

if TYPE_CHECKING:
    from minari import MinariDataset

#: The policies a dataset can be recorded with.
POLICIES: tuple[str, ...] = (*SCRIPTED_POLICIES, "threshold", "run")
#: How to install what recording needs.
INSTALL_HINT = 'pip install "reach-envs[minari]"'
#: Minari storage formats, in the order tried, with the module each needs.
STORAGE_MODULES: tuple[tuple[str, str], ...] = (("hdf5", "h5py"), ("arrow", "pyarrow"))
#: Minari's warnings about optional metadata left unset (an author is optional here)
_UNSET_FIELDS = r"`(author|author_email|code_permalink)` is set to None"


class MinariMissingError(ImportError):
    """Minari (or a storage backend of it) is not installed; the message says how to get it."""


def storage_format() -> str:
    """The Minari storage format to write (`STORAGE_MODULES`: the first one installed);
    `MinariMissingError` naming the install command when there is none, or no Minari."""
    if importlib.util.find_spec("minari") is None:
        raise MinariMissingError(f"recording a Minari dataset needs minari: {INSTALL_HINT}")
    for fmt, module in STORAGE_MODULES:
        if importlib.util.find_spec(module) is not None:
            return fmt
    raise MinariMissingError(
        "Minari is installed without a storage backend (h5py or pyarrow): "
        f'{INSTALL_HINT} (or pip install "minari[hdf5]")'
    )


@dataclass
class PolicySetup:
    """A policy ready to act: the stack it acts in (its top), the recorder under the stack, the
    policy and what the dataset's metadata says about it."""

    top: gym.Env
    recorder: StepRecorder
    policy: Policy
    algorithm_name: str
    record: dict[str, Any] = field(default_factory=dict)

    def close(self) -> None:
        self.top.close()


class RunPolicy:
    """A trained run's SB3 model acting by its most probable action."""

    def __init__(self, model: Any) -> None:
        self.model = model

    def reset(self, info: dict[str, Any]) -> None:
        pass

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        action, _ = self.model.predict(obs, deterministic=True)
        return int(action)


def run_policy(
    run_dir: str | os.PathLike[str], **base_kwargs: Any
) -> tuple[gym.Env, RunPolicy, dict[str, Any]]:
    """A run folder's policy on its rebuilt env stack: (the stack, the policy, a record of the
    run). `base_kwargs` (e.g. ``render_mode="rgb_array"``) are added to the run's env kwargs
    of the stack's ``gym.make`` env."""
    from baselines.rl.runs import load_policy, read_run_config, rebuild_env

    cfg = read_run_config(run_dir)
    model = load_policy(run_dir, cfg)
    own = model.get_env()
    if own is not None:
        own.close()  # the model's own copy of the stack: not needed to predict
    stack = rebuild_env(run_dir)
    if base_kwargs:

        def remake(base: gym.Env) -> gym.Env:
            base.close()
            return gym.make(cfg["env_id"], **{**cfg["env_kwargs"], **base_kwargs})

        stack = under_stack(stack, remake)
    record = {
        "path": str(Path(run_dir).resolve()),
        "algo": cfg["algo"],
        "predictor": cfg["predictor"].get("name"),
        "actions": cfg.get("actions"),
        "trained_steps": cfg.get("trained_steps"),
        "seed": cfg.get("seed"),
        "env_id": cfg["env_id"],
    }
    return stack, RunPolicy(model), record


def threshold_policy(
    env: gym.Env,
    predictor: str | None,
    checkpoint: str | os.PathLike[str] | None,
    threshold: float,
    fit_n_per_class: int = 10,
    seed: int = 0,
) -> tuple[Policy, dict[str, Any]]:
    """`ThresholdCommit` at `threshold` over the predictor `predictor` (fitted on synthesized
    reaches of `env`'s layout and sensor when it needs fitting) or the one saved at
    `checkpoint`; (the policy, a record of the predictor)."""
    import baselines
    from baselines.io import load_predictor
    from baselines.wrappers import ThresholdCommit
    from human_models.synthesis import synthesize
    from reach_envs.env import ReachEnv

    if (predictor is None) == (checkpoint is None):
        raise ValueError("the threshold policy needs a predictor: --predictor NAME or --checkpoint")
    u = env.unwrapped
    if not isinstance(u, ReachEnv):
        raise ValueError(f"the threshold policy acts in a reach-envs env, not {type(u).__name__}")
    if checkpoint is not None:
        pred = load_predictor(Path(checkpoint), layout=u.layout)
        record: dict[str, Any] = {"checkpoint": str(Path(checkpoint).resolve())}
    else:
        assert predictor is not None  # exactly one of predictor and checkpoint (checked above)
        pred = baselines.make(predictor)
        record = {}
        if pred.requires_fit:
            sensor = u.sensor.name
            data = synthesize(u.layout, n_per_class=fit_n_per_class, sensor=sensor, seed=seed)
            pred.fit(data)
            record["fitted_on"] = {"data": data.meta, "n_reaches": len(data)}
    if pred.uses_label:
        raise ValueError(
            f"predictor {pred.name!r} reads the true target (an upper bound); use --policy oracle"
        )
    record.update(name=pred.name, config=pred.config.to_dict(), threshold=float(threshold))
    return ThresholdCommit(pred, threshold, layout=u.layout), record


def setup_policy(
    policy: str,
    env_id: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    *,
    seed: int = 0,
    predictor: str | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
    threshold: float = 0.8,
    fit_n_per_class: int = 10,
    run_dir: str | os.PathLike[str] | None = None,
) -> PolicySetup:
    """The stack, recorder and policy of `record_dataset` (same arguments)."""
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r}; expected one of {POLICIES}")
    if (policy == "run") != (run_dir is not None):
        raise ValueError("a run folder (--run RUN) goes with policy 'run', and only with it")
    act: Policy
    if policy == "run":
        assert run_dir is not None  # policy 'run' goes with a run folder (checked above)
        stack, act, run = run_policy(run_dir)
        if env_id is not None and env_id != run["env_id"]:
            stack.close()
            raise ValueError(f"the run folder was trained on {run['env_id']}, not {env_id}")
        if env_kwargs:
            stack.close()
            raise ValueError("a run folder brings its own env kwargs; pass none with --run")
        name, record = f"run ({run['algo']}, {run['path']})", {"run": run}
    else:
        if env_id is None:
            raise ValueError("name the env (--env ID), e.g. ReachEnvs/Handover-v0")
        import reach_envs  # noqa: F401 - registers the ids

        stack = gym.make(env_id, **dict(env_kwargs or {}))
        if policy == "threshold":
            act, pred = threshold_policy(
                stack, predictor, checkpoint, threshold, fit_n_per_class, seed
            )
            name, record = f"threshold ({pred['name']}, {threshold:g})", {"predictor": pred}
        else:
            act, name, record = ScriptedPolicy(policy, stack, seed), policy, {}
    recorders: list[StepRecorder] = []

    def tap(env: gym.Env) -> gym.Env:
        recorders.append(StepRecorder(env))
        return recorders[-1]

    top = under_stack(stack, tap)
    return PolicySetup(top, recorders[0], act, name, {"policy": policy, **record})


def episode_buffer(index: int, episode: Episode, record_infos: bool) -> Any:
    """A Minari ``EpisodeBuffer`` of a recorded episode (dicts of per-step lists)."""
    from minari.data_collector import EpisodeBuffer

    return EpisodeBuffer(
        id=index,
        seed=episode.seed,
        observations=_stacked(episode.observations),
        actions=list(episode.actions),
        rewards=list(episode.rewards),
        terminations=list(episode.terminations),
        truncations=list(episode.truncations),
        infos=_stacked(episode.infos) if record_infos else None,
    )


def _stacked(items: list[Any]) -> Any:
    """Per-step values as Minari stores them: a dict of stacked values for dicts (nested), a
    list otherwise."""
    if items and isinstance(items[0], dict):
        return {k: _stacked([it[k] for it in items]) for k in items[0]}
    return list(items)


def _new_dataset_path(dataset_id: str) -> Path:
    """Where Minari will store the new dataset `dataset_id`.

    Raises:
        ValueError: the id is not of the form ``(namespace/)name-vN``, or the dataset exists.
    """
    from minari.dataset.minari_dataset import parse_dataset_id
    from minari.storage.datasets_root_dir import get_dataset_path

    try:
        parse_dataset_id(dataset_id)
    except (ValueError, TypeError):  # Minari's TypeError: no version
        raise ValueError(
            f"bad Minari dataset id {dataset_id!r}: the form is (namespace/)name-vN, "
            "e.g. reach-envs/handover-oracle-v0"
        ) from None
    path = Path(get_dataset_path(dataset_id))
    if path.exists():
        raise ValueError(
            f"the Minari dataset {dataset_id!r} already exists ({path}); choose another name or "
            f"version, or delete it (minari delete {dataset_id})"
        )
    return path


def record_dataset(
    policy: str,
    episodes: int,
    dataset_id: str,
    env_id: str | None = None,
    env_kwargs: Mapping[str, Any] | None = None,
    *,
    seed: int = 0,
    predictor: str | None = None,
    checkpoint: str | os.PathLike[str] | None = None,
    threshold: float = 0.8,
    fit_n_per_class: int = 10,
    run_dir: str | os.PathLike[str] | None = None,
    record_infos: bool = True,
    author: str | None = None,
    description: str | None = None,
    progress: bool = False,
) -> MinariDataset:
    """Record `episodes` episodes (env seeds ``seed + i``) of `policy` in `env_id` (with
    `env_kwargs`; a run folder's own env with ``policy="run"``) as the Minari dataset
    `dataset_id` (``(namespace/)name-vN``); returns it, loaded.

    Args:
        predictor: the ``threshold`` policy's predictor by name (fitted on synthesized reaches
            of the env's layout and sensor when it needs fitting).
        checkpoint: or a saved, fitted one (``reach-envs train-predictor``'s ``.npz``).
        threshold: the ``threshold`` policy's top probability to commit.
        fit_n_per_class: synthesized reaches per motion class the predictor is fitted on.
        run_dir: the ``run`` policy's run folder.
        record_infos: store the env's infos (the same keys at reset and every step).
        progress: show a progress bar over the episodes.
    Raises:
        MinariMissingError: Minari or its storage backend is missing.
        ValueError: a bad argument, or a dataset `dataset_id` that already exists.
    """
    fmt = storage_format()
    import minari

    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    path = _new_dataset_path(dataset_id)
    setup = setup_policy(
        policy,
        env_id,
        env_kwargs,
        seed=seed,
        predictor=predictor,
        checkpoint=checkpoint,
        threshold=threshold,
        fit_n_per_class=fit_n_per_class,
        run_dir=run_dir,
    )
    try:
        buffers = _play(setup, episodes, seed, record_infos, progress)
        _save(dataset_id, path, setup, buffers, seed, episodes, author, description, fmt)
    finally:
        setup.close()
    return minari.load_dataset(dataset_id)


def _save(
    dataset_id: str,
    path: Path,
    setup: PolicySetup,
    buffers: list[Any],
    seed: int,
    episodes: int,
    author: str | None,
    description: str | None,
    data_format: str,
) -> None:
    """Write the recorded `buffers` as the Minari dataset `dataset_id` (stored at `path`) with
    the recording's own metadata under ``reach_envs`` (policy, env id and kwargs, env seeds,
    reach-envs version); no half-written dataset is left when that fails."""
    import minari

    base = setup.recorder.env
    spec = base.spec
    if spec is None:
        raise ValueError(f"the recorded env {base} has no EnvSpec: make it with gym.make")
    meta = {
        **setup.record,
        "env_id": spec.id,
        "env_kwargs": dict(spec.kwargs),
        "seeds": [seed, seed + episodes - 1],
        "version": _version(),
    }
    description = description or (
        f"{episodes} episodes of {spec.id} (env seeds {seed}..{seed + episodes - 1}), "
        f"robot policy: {setup.algorithm_name}; recorded with reach-envs record-dataset"
    )
    try:
        with warnings.catch_warnings():  # Minari's advice to name an author, a link, ...
            warnings.filterwarnings("ignore", message=_UNSET_FIELDS, category=UserWarning)
            dataset = minari.create_dataset_from_buffers(
                dataset_id,
                buffers,
                env=base,
                eval_env=spec,
                algorithm_name=setup.algorithm_name,
                author=author,
                description=description,
                data_format=data_format,
                requirements=[f"reach-envs=={meta['version']}"] if meta["version"] else None,
            )
        dataset.storage.update_metadata({"reach_envs": to_jsonable(meta)})
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)  # no half-written dataset
        raise


def _play(
    setup: PolicySetup, episodes: int, seed: int, record_infos: bool, progress: bool
) -> list[Any]:
    from tqdm import tqdm

    buffers = []
    for i in tqdm(range(episodes), desc="episodes", unit="ep", disable=not progress):
        run_episode(setup.top, setup.policy, seed=seed + i)
        buffers.append(episode_buffer(i, setup.recorder.episode, record_infos))
    return buffers


def _version() -> str | None:
    """reach-envs' version for the dataset's requirements (None when it is not known)."""
    version = distribution_version()
    return None if version == UNKNOWN else version
