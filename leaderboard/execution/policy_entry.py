"""A trained RL run (`reach-envs train`) as a board row: its entry, its identity, its submission.

A policy entry is an `Entry` of kind ``policy`` whose factory target is ``<run folder>:policy``
(absolute path). Its tasks run only the online part (`leaderboard.execution.policy_sandbox`): the
run's predictor and SB3 policy act, in a jailed child, on the same paired test episodes as the
predictors' tuned commit rules. The parent reads only the run's ``config.json`` and hashes its
files; the weights are loaded in the child (`baselines.rl.runs.load_policy`: weights only).
"""

from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path
from typing import Any

from leaderboard.execution.entries import Entry
from leaderboard.trust.sandbox import FactorySpec

#: `Entry.kind` of a trained RL run
POLICY_KIND = "policy"
#: the attribute part of a policy entry's factory target
POLICY_ATTR = "policy"


def run_dir_of(entry: Entry) -> Path:
    """The run folder of a policy `entry`."""
    return Path(entry.spec.target.rpartition(":")[0])


def check_run_folder(run_dir: str | Path) -> dict[str, Any]:
    """The run folder's config after checking, without loading any of it, that it holds what
    scoring needs (config, policy weights, predictor checkpoint). Raises
    `baselines.rl.runs.RunFolderError` naming the problem and the fix."""
    from baselines.rl.runs import (
        MAX_RUN_FILE_BYTES,
        MODEL_FILE,
        POLICY_FILE,
        RunFolderError,
        read_run_config,
    )
    from human_models.fileio import BoundedReadError, check_size

    run_dir = Path(run_dir)
    cfg = read_run_config(run_dir)
    fix = f"re-create it with `reach-envs train ... --out {run_dir}`"
    zpath, own = run_dir / MODEL_FILE, run_dir / POLICY_FILE
    for path in (own, zpath):  # sizes as declared (a sparse file counts whole), before reading
        try:
            if path.is_file():
                check_size(path, MAX_RUN_FILE_BYTES, fix)
        except BoundedReadError as exc:
            raise RunFolderError(str(exc)) from None
    if not own.is_file():
        if not zpath.is_file():
            raise RunFolderError(f"{zpath}: missing (training did not finish?); {fix}")
        try:
            with zipfile.ZipFile(zpath) as zf:
                if POLICY_FILE not in zf.namelist():
                    raise RunFolderError(
                        f"{zpath}: holds no {POLICY_FILE} (not an SB3 model); {fix}"
                    )
        except zipfile.BadZipFile as exc:
            raise RunFolderError(f"{zpath}: corrupted ({exc}); {fix}") from exc
    return cfg


def run_sha256(run_dir: str | Path, cfg: dict[str, Any]) -> str:
    """SHA-256 (hex) over the files that decide the run's actions: ``config.json``, the policy
    weights (``policy.pth``, else ``model.zip``) and the predictor checkpoint, each confined to
    the run folder, its size checked first and its bytes hashed in 1 MiB blocks
    (`human_models.fileio.BoundedReadError` otherwise)."""
    from baselines.rl.runs import CONFIG_FILE, MAX_RUN_FILE_BYTES, MODEL_FILE, POLICY_FILE
    from human_models.fileio import check_size, confined, file_sha256

    run_dir = Path(run_dir)
    weights = run_dir / POLICY_FILE if (run_dir / POLICY_FILE).is_file() else run_dir / MODEL_FILE
    names = [CONFIG_FILE, weights.name]
    if cfg["predictor"].get("checkpoint"):
        names.append(str(cfg["predictor"]["checkpoint"]))
    fix = "keep the run folder as `reach-envs train` wrote it"
    h = hashlib.sha256()
    for name in names:
        path = confined(run_dir, name, fix)
        check_size(path, MAX_RUN_FILE_BYTES, fix)
        h.update(name.encode() + b"\0" + bytes.fromhex(file_sha256(path)))
    return h.hexdigest()


def run_info(run_dir: str | Path) -> dict[str, Any]:
    """What a policy's task blocks record about the run: folder, hash, env id, layout, sensor,
    env kwargs, algorithm, action mode, action repeat, predictor and its training data, training
    steps and seed (`check_run_folder` first)."""
    from human_models.layouts import get_layout
    from reach_envs.registration import ENV_LAYOUTS

    run_dir = Path(run_dir)
    cfg = check_run_folder(run_dir)
    pred = cfg["predictor"]
    layout = ENV_LAYOUTS.get(cfg["env_id"])
    kwargs = dict(cfg["env_kwargs"])
    default = get_layout(layout).default_sensor if layout else None
    return {
        "run_dir": str(run_dir),
        "sha256": run_sha256(run_dir, cfg),
        "env_id": cfg["env_id"],
        "layout": layout,
        "sensor": kwargs.get("sensor") or pred.get("sensor") or default,
        "env_kwargs": kwargs,
        "algo": cfg["algo"],
        "actions": cfg.get("actions", "targets"),
        "action_repeat": int(cfg.get("action_repeat", 1)),
        "predictor": pred.get("name"),
        "predictor_train_data": pred.get("train_data"),
        "trained_steps": cfg.get("trained_steps"),
        "seed": cfg.get("seed"),
    }


def policy_label(info: dict[str, Any]) -> str:
    """The ``policy`` of a policy's online block: algorithm, action mode, repeat, predictor."""
    return (
        f"{info['algo']} policy (SB3, argmax actions), actions={info['actions']}, "
        f"action_repeat={info['action_repeat']}, predictor={info['predictor']}"
    )


def policy_entry(run_dir: str | Path, name: str | None = None) -> Entry:
    """The board row of the run folder `run_dir` (default name ``<algo>-<folder name>``);
    `RunFolderError` for a malformed run folder."""
    run_dir = Path(run_dir).resolve()
    cfg = check_run_folder(run_dir)
    label = name if name is not None else f"{cfg['algo']}-{run_dir.name}"
    return Entry(label, FactorySpec(f"{run_dir}:{POLICY_ATTR}"), POLICY_KIND)
