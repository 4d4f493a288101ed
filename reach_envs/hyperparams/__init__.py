"""RL Baselines3 Zoo hyperparameter files of every env id (`ZOO_ALGOS`; docs/rl_zoo.md).

``python -m rl_zoo3.train --algo ppo --env ReachEnvs/Handover-v0 --gym-packages reach_envs
--conf-file "$(python -m reach_envs.hyperparams ppo)"`` trains with them; `hyperparams_path`
gives the file of an algorithm (``python -m reach_envs.hyperparams ALGO`` prints it).
"""

from __future__ import annotations

from pathlib import Path

#: Zoo algorithm name -> what it is. All fit the scenes' ``Discrete(K + 1)`` actions; sb3-contrib's
#: MaskablePPO is left out: every action is legal at every step (a mask of ones is PPO).
ZOO_ALGOS: dict[str, str] = {
    "ppo": "PPO",
    "a2c": "A2C",
    "dqn": "DQN",
    "ppo_lstm": "RecurrentPPO (sb3-contrib)",
}


def hyperparams_path(algo: str) -> Path:
    """The hyperparameter file (YAML) of Zoo algorithm `algo` (a key of `ZOO_ALGOS`)."""
    if algo not in ZOO_ALGOS:
        raise ValueError(f"no hyperparameters for {algo!r}; shipped: {sorted(ZOO_ALGOS)}")
    return Path(__file__).with_name(f"{algo}.yml")
