"""The stable-baselines3 algorithms `train` offers, the action spaces they fit and their
default hyperparameters."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from stable_baselines3.common.base_class import BaseAlgorithm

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
#: Overrides of `DEFAULT_HYPERPARAMS` with ``actions="top"``: no entropy bonus. The policy then
#: only times its commit; an entropy bonus keeps the per-step commit probability soft, so the
#: sampled policy commits (at a random step) while the argmax policy never does (measured in
#: docs/results_rl.md).
TOP_HYPERPARAMS: dict[str, dict[str, Any]] = {"ppo": {"ent_coef": 0.0}, "a2c": {"ent_coef": 0.0}}


def algo_class(algo: str) -> type[BaseAlgorithm]:
    """The SB3 class of `algo` (a key of `ALGOS`, case-insensitive)."""
    key = algo.lower()
    if key not in ALGOS:
        raise ValueError(f"unknown algorithm {algo!r}; expected one of {sorted(ALGOS)}")
    import stable_baselines3

    return getattr(stable_baselines3, ALGOS[key])


def algos_for(action_space: Any) -> list[str]:
    """Algorithm names (keys of `ALGOS`) that support `action_space` (a Gymnasium space)."""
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
