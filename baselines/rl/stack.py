"""The env stack a policy is trained and scored in.

``gym.make(env_id, **env_kwargs)`` → `ActionRepeat` (optional) → `PredictorObservation(env,
predictor)` (optional; the belief added to the observation) → `BeliefRankActions` (with a
predictor by default: 0 waits, 1 commits to the belief's top target, so the policy learns *when*
to commit) → ``FlattenObservation`` (only if the observation is still a ``Dict``). Training adds
SB3's ``Monitor``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from functools import partial
from pathlib import Path
from typing import Any

import gymnasium as gym

#: The `train` predictor name for raw observations (no belief).
PREDICTOR_NONE = "none"
#: Action modes of the env stack: ``targets`` = the env's own ``Discrete(K+1)`` (0 waits, k
#: commits to target k-1); ``top`` = `BeliefRankActions`: 0 waits, 1 commits to the belief's top
#: target (the threshold rule's policy class; needs a predictor).
ACTION_MODES: tuple[str, ...] = ("targets", "top")
#: `train`'s default: ``top`` with a predictor, ``targets`` without.
ACTIONS_AUTO = "auto"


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
) -> gym.Env:
    """``gym.make(env_id, **env_kwargs)``, then `ActionRepeat` (when `action_repeat` > 1: one
    decision every `action_repeat` frames), then `PredictorObservation` with the predictor saved
    at `predictor_path` (None: raw observations), then `BeliefRankActions` when `actions` is
    ``"top"`` (wait / commit to the belief's top target), then ``FlattenObservation`` if the
    observation is still a ``Dict``. Top-level and picklable through `functools.partial`
    (SubprocVecEnv)."""
    import reach_envs  # noqa: F401 - registers the ids
    from baselines.io import load_predictor
    from baselines.wrappers import ActionRepeat, BeliefRankActions, PredictorObservation

    check_actions(actions, predictor_path is not None)
    env = gym.make(env_id, **dict(env_kwargs or {}))
    if action_repeat > 1:
        env = ActionRepeat(env, action_repeat)
    if predictor_path is not None:
        env = PredictorObservation(env, load_predictor(Path(predictor_path)))
        if actions == "top":
            env = BeliefRankActions(env, ranks=1)
    if isinstance(env.observation_space, gym.spaces.Dict):
        env = gym.wrappers.FlattenObservation(env)
    return env


def stack_factory(cfg: Mapping[str, Any], run_dir: Path) -> Callable[[], gym.Env]:
    """A picklable `make_env_stack` call for the run config `cfg` of the run folder `run_dir`."""
    ckpt = cfg["predictor"]["checkpoint"]
    return partial(
        make_env_stack,
        cfg["env_id"],
        cfg["env_kwargs"],
        None if ckpt is None else str(run_dir / ckpt),
        int(cfg.get("action_repeat", 1)),
        str(cfg.get("actions", "targets")),
    )
