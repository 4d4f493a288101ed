"""Multi-agent learning on the PettingZoo parallel env: the human and the robot both learn.

Method: **independent PPO, alternating** (a best-response loop). `AgentView` exposes one agent
of a PettingZoo ``ParallelEnv`` as a Gymnasium env while every other agent acts with a *frozen*
policy; `train_alternating` trains each agent in turn for a block of steps against the other's
latest frozen policy. We chose this over parameter sharing because the two agents have different
observation and action spaces (the human: a continuous hand-velocity command, knows its target;
the robot: ``Discrete(K+1)`` wait/commit, does not), so a shared network would need padding and
an agent-id input for no gain.

Rewards: the robot learns from its own reward (the single-agent reward terms); the human learns
from ``human_reward``, by default the env's reward for the human plus a *legibility bonus*: the
robot's correctness and earliness terms (``r_correct + r_early`` in the robot's info), so the
human is paid when the robot commits early and right and learns reaches that give its target
away early (legible motion).

The experiment (`legibility_experiment`): robot A is trained against scripted humans; then the
human and robot B are co-trained; the report compares the robot's decision time (s and fraction
of the reach) and accuracy against scripted humans and against the learned, legible human.

The robot can be given a predictor's belief and wait / commit-to-top actions with
`baselines.wrappers.RobotBelief` around the parallel env.

Example::

    import reach_envs
    from baselines.rl.marl import legibility_experiment
    report = legibility_experiment(
        lambda human: reach_envs.parallel_env(scene="handover", human=human),
        rounds=3, steps_per_round=20_000, episodes=200)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict
from typing import Any

import gymnasium as gym
import numpy as np

from baselines.rl.algos import DEFAULT_HYPERPARAMS
from human_models.stats import bootstrap_ci

Policy = Callable[[Any], Any]
"""A frozen policy: observation -> action (an SB3 model is wrapped by `frozen`)."""
ParallelFactory = Callable[[], Any]
"""A callable returning a new PettingZoo ``ParallelEnv``."""
HumanReward = Callable[[float, dict[str, Any], dict[str, Any]], float]
"""(human's env reward, human's info, robot's info) -> reward the human learns from."""

#: Robot info terms the legibility bonus pays the human (the robot committing early and right).
LEGIBILITY_TERMS: tuple[str, ...] = ("r_correct", "r_early")


def frozen(model: Any, deterministic: bool = True) -> Policy:
    """A frozen `Policy` from an SB3 model (or any object with ``predict``)."""

    def act(obs: Any) -> Any:
        a, _ = model.predict(obs, deterministic=deterministic)
        return a

    return act


def legibility_reward(weight: float = 1.0) -> HumanReward:
    """The human's env reward plus `weight` × the robot's ``r_correct + r_early`` (this step)."""
    if not (math.isfinite(weight) and weight >= 0):
        raise ValueError(f"weight must be a finite number >= 0, got {weight!r}")

    def reward(r_human: float, info_h: dict[str, Any], info_r: dict[str, Any]) -> float:
        bonus = sum(float(info_r.get(k, 0.0)) for k in LEGIBILITY_TERMS)
        return float(r_human) + weight * bonus

    return reward


class AgentView(gym.Env):
    """One agent of a PettingZoo parallel env as a Gymnasium env; the others act with frozen
    policies (`set_policy` swaps one in). Observation and action spaces are the agent's own.

    Args:
        make_parallel: returns the ``ParallelEnv`` (built once, here).
        agent: the learning agent's name (one of ``possible_agents``).
        others: name -> frozen `Policy` of every other agent (a missing agent that must act
            raises `ValueError` at ``reset``).
        reward: for the human, a `HumanReward` shaping its reward; None: the env's own reward.
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012 - gym convention

    def __init__(
        self,
        make_parallel: ParallelFactory,
        agent: str,
        others: Mapping[str, Policy] | None = None,
        reward: HumanReward | None = None,
    ) -> None:
        self.par = make_parallel()
        if agent not in self.par.possible_agents:
            raise ValueError(f"unknown agent {agent!r}; expected one of {self.par.possible_agents}")
        self.agent = agent
        self.others: dict[str, Policy] = dict(others or {})
        self.reward_fn = reward
        self.observation_space = self.par.observation_space(agent)
        self.action_space = self.par.action_space(agent)
        self._obs: dict[str, Any] = {}
        self.last_infos: dict[str, dict[str, Any]] = {}

    def set_policy(self, agent: str, policy: Policy) -> None:
        """Freeze `policy` for `agent` (takes effect at the next step)."""
        if agent == self.agent or agent not in self.par.possible_agents:
            others = [a for a in self.par.possible_agents if a != self.agent]
            raise ValueError(f"can only set the policy of {others}, not {agent!r}")
        self.others[agent] = policy

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._obs, infos = self.par.reset(seed=seed, options=options)
        missing = [a for a in self.par.agents if a != self.agent and a not in self.others]
        if missing:
            raise ValueError(f"no frozen policy for agent(s) {missing}; pass them in `others`")
        self.last_infos = infos
        return self._obs[self.agent], dict(infos.get(self.agent, {}))

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        actions = {self.agent: action}
        for a in self.par.agents:
            if a != self.agent:
                actions[a] = self.others[a](self._obs[a])
        obs, rew, term, trunc, infos = self.par.step(actions)
        self._obs = {**self._obs, **obs}
        self.last_infos = infos
        me = self.agent
        info = dict(infos.get(me, {}))
        r = float(rew.get(me, 0.0))
        if self.reward_fn is not None:
            r = self.reward_fn(r, info, dict(infos.get("robot", {})))
        done_all = not self.par.agents
        terminated = bool(term.get(me, False)) or (done_all and not trunc.get(me, False))
        truncated = bool(trunc.get(me, False))
        return self._obs[me], r, terminated, truncated, info

    def close(self) -> None:
        self.par.close()


def _ppo(env: gym.Env, seed: int, hyperparams: Mapping[str, Any] | None) -> Any:
    """A fresh PPO learner on `env` with `train`'s PPO defaults updated by `hyperparams`."""
    from stable_baselines3 import PPO

    hp = {**DEFAULT_HYPERPARAMS["ppo"], **dict(hyperparams or {})}
    return PPO("MlpPolicy", env, seed=seed, device="cpu", verbose=0, **hp)


def train_alternating(
    make_parallel: ParallelFactory,
    *,
    rounds: int = 3,
    steps_per_round: int = 10_000,
    seed: int = 0,
    human_reward: HumanReward | None = None,
    hyperparams: Mapping[str, Any] | None = None,
    robot_warmup: Policy | None = None,
) -> tuple[Any, Any]:
    """Independent PPO, alternating: in each round the human trains `steps_per_round` steps
    against the frozen robot, then the robot trains as long against the frozen human. Before the
    first round the robot is `robot_warmup` (default: always wait, 0) so the human first learns to
    reach. Returns (human model, robot model)."""
    if rounds < 1 or steps_per_round < 1:
        raise ValueError("rounds and steps_per_round must be >= 1")
    human_reward = human_reward or legibility_reward()
    hview = AgentView(
        make_parallel, "human", {"robot": robot_warmup or (lambda o: 0)}, human_reward
    )
    human = _ppo(hview, seed, hyperparams)
    rview = AgentView(make_parallel, "robot", {"human": frozen(human)})
    robot = _ppo(rview, seed + 1, hyperparams)
    for _ in range(rounds):
        human.learn(steps_per_round, reset_num_timesteps=False)
        rview.set_policy("human", frozen(human))
        robot.learn(steps_per_round, reset_num_timesteps=False)
        hview.set_policy("robot", frozen(robot))
    return human, robot


def robot_metrics(
    make_parallel: ParallelFactory,
    robot: Policy,
    human: Policy | None,
    seeds: Sequence[int],
) -> dict[str, dict[str, float]]:
    """The robot's accuracy, decision time (s), decision fraction and return over one episode
    per seed, with 95 % bootstrap CIs (`human_models.stats.bootstrap_ci`, as ``{"mean", "lo",
    "hi", "n"}`` records). `human`: a frozen human policy, or None for a scripted-human env (the
    human's action is ignored; 0 is sent)."""
    view = AgentView(make_parallel, "robot", {"human": human or _null_action(make_parallel)})
    rows: dict[str, list[float]] = {"accuracy": [], "decision_time_s": [], "decision_fraction": []}
    rows["reward"] = []
    try:
        for s in seeds:
            obs, info = view.reset(seed=int(s))
            ret, done = 0.0, False
            while not done:
                obs, r, term, trunc, info = view.step(robot(obs))
                ret += r
                done = term or trunc
            dt = float(info.get("decision_time_s", math.nan))
            ok = dt >= 0 and math.isfinite(dt)
            rows["accuracy"].append(float(bool(info.get("correct", False))))
            rows["decision_time_s"].append(dt if ok else math.nan)
            rows["decision_fraction"].append(
                float(info.get("decision_fraction", math.nan)) if ok else math.nan
            )
            rows["reward"].append(ret)
    finally:
        view.close()
    return {k: asdict(bootstrap_ci(v)) for k, v in rows.items()}


def _null_action(make_parallel: ParallelFactory) -> Policy:
    """A human policy sending a zero action (ignored by a scripted human)."""
    par = make_parallel()
    space = par.action_space("human")
    par.close()
    zero = np.zeros(space.shape, dtype=space.dtype) if space.shape else 0
    return lambda obs: zero


def legibility_experiment(
    make_parallel_for: Callable[[str], Any],
    *,
    learned_human: str = "velocity",
    rounds: int = 3,
    steps_per_round: int = 10_000,
    episodes: int = 200,
    seed: int = 0,
    hyperparams: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """Robot decision time against scripted humans vs against the learned, legible human.

    Args:
        make_parallel_for: ``human_mode -> ParallelEnv``; called with ``"scripted"`` and with
            `learned_human` (the mode in which the human's actions drive the hand).
        rounds: `train_alternating` rounds; robot A (scripted humans) gets the same number of
            robot steps, ``rounds * steps_per_round``.
        steps_per_round: `train_alternating` steps per round.
        episodes: evaluation episodes per condition (env seeds ``1_000_000 + i``).
    """

    def scripted() -> Any:
        return make_parallel_for("scripted")

    def learned() -> Any:
        return make_parallel_for(learned_human)

    view = AgentView(scripted, "robot", {"human": _null_action(scripted)})
    robot_a = _ppo(view, seed, hyperparams)
    robot_a.learn(rounds * steps_per_round)
    view.close()
    human, robot_b = train_alternating(
        learned, rounds=rounds, steps_per_round=steps_per_round, seed=seed, hyperparams=hyperparams
    )
    seeds = [1_000_000 + i for i in range(episodes)]
    return {
        "method": "independent PPO, alternating best responses (baselines.rl.marl)",
        "rounds": rounds,
        "steps_per_round": steps_per_round,
        "episodes": episodes,
        "robot_vs_scripted": robot_metrics(scripted, frozen(robot_a), None, seeds),
        "robot_vs_learned_human": robot_metrics(learned, frozen(robot_b), frozen(human), seeds),
    }


__all__ = [
    "LEGIBILITY_TERMS",
    "AgentView",
    "HumanReward",
    "Policy",
    "frozen",
    "legibility_experiment",
    "legibility_reward",
    "robot_metrics",
    "train_alternating",
]
