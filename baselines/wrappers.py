"""Predictors inside the environments: observation wrappers, a threshold commit policy, action
wrappers, and the same for the robot of the PettingZoo parallel env.

Env contract used (`reach_envs`): ``reset()`` and every ``step()`` return
``info["sensor_frames"]``, a dict with ``t`` (n,) seconds since the reach start, ``hand`` (n, 3)
observed hand positions in metres, world frame (NaN on dropouts) and optionally ``joints``
(n, 13, 3); the info (the same keys at reset and step) has ``layout`` (name), ``start`` (index or
-1), ``task_prior`` ((K,), uniform in scenes without task sequences) and ``n_targets``;
``env.unwrapped.layout`` is the `Layout`; actions are ``Discrete(K+1)``: 0 waits, k commits to
target k-1. The observation is a ``Dict`` (with ``elapsed`` (1,) in [0, 1])
or, with ``flatten=True``, a ``Box``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, SupportsFloat, cast

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.utils import RecordConstructorArgs
from pettingzoo.utils.wrappers import BaseParallelWrapper

from baselines.base import Belief, BeliefSource, Frame, Predictor
from baselines.commit_rules import CommitRule
from human_models import Layout, get_layout

if TYPE_CHECKING:
    from reach_envs.env import ReachEnv


def frames_from_info(info: dict[str, Any]) -> list[Frame]:
    """The `Frame`s of ``info["sensor_frames"]`` (empty when absent or empty), without the
    placeholders the env sends after the reach's end (``recorded`` False): a predictor is fed
    the recorded frames only."""
    sf = info.get("sensor_frames")
    if not sf:
        return []
    t = np.asarray(sf["t"], dtype=np.float64)
    hand = np.asarray(sf["hand"], dtype=np.float64).reshape(len(t), 3)
    joints = sf.get("joints")
    recorded = np.asarray(sf.get("recorded", np.ones(len(t), dtype=bool)), dtype=bool)
    out = []
    for i in np.flatnonzero(recorded):
        out.append(
            Frame(
                t=float(t[i]),
                hand=hand[i],
                joints=None if joints is None else np.asarray(joints[i], dtype=np.float64),
            )
        )
    return out


def _reset_predictor(predictor: BeliefSource, layout: Layout, info: dict[str, Any]) -> Belief:
    start = info.get("start", -1)
    prior = info.get("task_prior")
    predictor.reset(
        layout,
        start=None if start is None or int(start) < 0 else int(start),
        prior=None if prior is None else np.asarray(prior, dtype=np.float64),
    )
    k = layout.n_targets
    return Belief(np.full(k, 1.0 / k))


def _entropy(p: np.ndarray) -> float:
    q = p[p > 0]
    return float(-(q * np.log(q)).sum())


def belief_box(space: spaces.Box, k: int) -> spaces.Box:
    """`space` (a 1-D ``Box``) extended by the K + 2 values of `belief_features`."""
    low = np.concatenate([space.low, np.zeros(k + 2)]).astype(space.dtype)
    high = np.concatenate([space.high, np.ones(k + 1), [np.log(k) + 1e-6]]).astype(space.dtype)
    return spaces.Box(low, high, dtype=space.dtype)


def belief_features(probs: np.ndarray) -> np.ndarray:
    """The K + 2 belief values added to a flat observation: probabilities, top probability and
    entropy (nats), float32."""
    p = np.asarray(probs, dtype=np.float64)
    return np.concatenate([p, [p.max(), _entropy(p)]]).astype(np.float32)


class PredictorObservation(gym.Wrapper, RecordConstructorArgs):
    """Adds a predictor's belief to the observation.

    On ``reset`` the predictor is reset with the env's layout, the start index (when not -1)
    and the task prior; every frame of ``info["sensor_frames"]`` is passed to ``update``. The
    observation gains ``belief`` (K,) probabilities, ``belief_top`` (1,) the top probability and
    ``belief_entropy`` (1,) in nats; a ``Box`` observation is extended by the same K + 2 values
    (in that order). Between frames (no new sensor frame) the last belief is repeated.

    Args:
        env: a reach-envs environment (see the module docstring).
        predictor: a fitted predictor for the env's layout.
    """

    def __init__(self, env: gym.Env, predictor: Predictor) -> None:
        RecordConstructorArgs.__init__(self, predictor=predictor)
        gym.Wrapper.__init__(self, env)
        self.predictor = predictor
        self.layout: Layout = cast("ReachEnv", env.unwrapped).layout
        k = self.layout.n_targets
        extra = {
            "belief": spaces.Box(0.0, 1.0, (k,), np.float32),
            "belief_top": spaces.Box(0.0, 1.0, (1,), np.float32),
            "belief_entropy": spaces.Box(0.0, float(np.log(k)) + 1e-6, (1,), np.float32),
        }
        space = env.observation_space
        if isinstance(space, spaces.Dict):
            clash = set(extra) & set(space.spaces)
            if clash:
                raise ValueError(f"observation already has keys {sorted(clash)}")
            self.observation_space = spaces.Dict({**space.spaces, **extra})
        elif isinstance(space, spaces.Box) and len(space.shape) == 1:
            self.observation_space = belief_box(space, k)
        else:
            raise ValueError(
                f"PredictorObservation needs a Dict or 1-D Box observation space, got {space}"
            )
        self.belief = Belief(np.full(k, 1.0 / k))

    def _feed(self, info: dict[str, Any]) -> None:
        for f in frames_from_info(info):
            self.belief = self.predictor.update(f)

    def _augment(self, obs: Any) -> Any:
        f = belief_features(self.belief.probs)
        if isinstance(self.observation_space, spaces.Dict):
            return {**obs, "belief": f[:-2], "belief_top": f[-2:-1], "belief_entropy": f[-1:]}
        return np.concatenate([np.asarray(obs), f]).astype(self.observation_space.dtype)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self.belief = _reset_predictor(self.predictor, self.layout, info)
        self._feed(info)
        return self._augment(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        self._feed(info)
        return self._augment(obs), reward, terminated, truncated, info


class ThresholdCommit:
    """Commit policy on a `CommitRule`: wait (action 0) until the top target probability
    reaches `threshold`, at least `min_frames` sensor frames have arrived and the elapsed
    fraction reaches `min_fraction`, then commit to the top target (action ``top + 1``); with
    `recommit_margin` set, re-commit when another target leads by the margin (hysteresis),
    else wait from then on.

    The elapsed fraction is read from ``obs["elapsed"]`` (a Dict observation; reach-envs gives
    time since the reach start over the time limit), else from ``info["elapsed"]``; when neither
    exists and ``min_fraction > 0`` the call raises ``KeyError``.

    Args:
        predictor: a fitted predictor fed from ``info["sensor_frames"]``, or None to read the
            belief from ``obs["belief"]`` of a `PredictorObservation` wrapper (one frame a call).
        threshold: top probability needed to commit, in [0, 1].
        min_fraction: elapsed fraction needed to commit, in [0, 1].
        layout: the layout (default: looked up from ``info["layout"]`` at `reset`).
        min_frames: frames needed before the first commit (>= 1).
        recommit_margin: re-commit margin, or None (commit once).
    """

    def __init__(
        self,
        predictor: BeliefSource | None,
        threshold: float = 0.8,
        min_fraction: float = 0.0,
        layout: Layout | None = None,
        *,
        min_frames: int = 1,
        recommit_margin: float | None = None,
    ) -> None:
        if not 0.0 <= min_fraction <= 1.0:
            raise ValueError(f"min_fraction must be in [0, 1], got {min_fraction}")
        self.rule = CommitRule(float(threshold), int(min_frames), recommit_margin)
        self.predictor = predictor
        self.threshold = self.rule.threshold
        self.min_fraction = float(min_fraction)
        self.layout = layout
        self.committed: int | None = None
        self.belief: Belief | None = None
        self.n_frames = 0

    @classmethod
    def from_rule(
        cls, predictor: BeliefSource | None, rule: CommitRule, layout: Layout | None = None
    ) -> ThresholdCommit:
        """The policy of `rule` (no elapsed-fraction condition)."""
        return cls(
            predictor,
            rule.threshold,
            0.0,
            layout,
            min_frames=rule.min_frames,
            recommit_margin=rule.recommit_margin,
        )

    def reset(self, info: dict[str, Any]) -> None:
        """Start an episode with the info dict returned by ``env.reset``. The frames it holds
        are consumed by the first call."""
        self.committed = None
        self.n_frames = 0
        self._pending: dict[str, Any] | None = info
        if self.predictor is not None:
            layout = self.layout or get_layout(info["layout"])
            self.belief = _reset_predictor(self.predictor, layout, info)

    def _elapsed(self, obs: Any, info: dict[str, Any]) -> float:
        if isinstance(obs, dict) and "elapsed" in obs:
            return float(np.asarray(obs["elapsed"]).reshape(-1)[0])
        if "elapsed" in info:
            return float(info["elapsed"])
        if self.min_fraction > 0:
            raise KeyError(
                "ThresholdCommit(min_fraction>0) reads obs['elapsed'] (Dict observation) or "
                "info['elapsed']; neither is present"
            )
        return 1.0

    def _observe(self, obs: Any, info: dict[str, Any]) -> None:
        if self.predictor is not None:
            infos = [info]
            pending = getattr(self, "_pending", None)
            if pending is not None and pending is not info:
                infos.insert(0, pending)
            self._pending = None
            for inf in infos:
                for f in frames_from_info(inf):
                    self.belief = self.predictor.update(f)
                    self.n_frames += 1
            return
        if not isinstance(obs, dict) or "belief" not in obs:
            raise KeyError(
                "ThresholdCommit(predictor=None) needs obs['belief']; wrap the "
                "env in PredictorObservation"
            )
        self.belief = Belief(np.asarray(obs["belief"], dtype=np.float64))
        self.n_frames += 1

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        """The action for the current step (pass the latest obs and info)."""
        self._observe(obs, info)
        if self.belief is None or (self.committed is not None and not self.rule.recommits):
            return 0
        if self.committed is None and self._elapsed(obs, info) < self.min_fraction:
            return 0
        new = self.rule.decide(self.belief.probs, self.n_frames, self.committed)
        if new is None or new == self.committed:
            return 0
        self.committed = new
        return new + 1


class BeliefRankActions(gym.Wrapper, RecordConstructorArgs):
    """Commit actions relative to the belief: ``Discrete(1 + ranks)`` where 0 waits (keeps the
    current commitment) and ``i`` commits to the i-th most probable target of the current belief
    (1 = the top target). Committing to the target already committed to changes nothing, so
    "wait, then commit to the top" — `ThresholdCommit`'s whole policy class — is two actions, and
    the policy learns *when* to commit instead of also learning which of K indices is the top.

    The observation gains ``committed_to_top`` (1,): 1 when the current commitment
    (``info["commitment"]``) is the belief's top target, else 0 — so "re-commit when the top
    changed" is one input, not a comparison of two one-hots the policy would have to learn. A
    ``Box`` observation is extended by that value.

    Args:
        env: a `PredictorObservation` or a wrapper around one (searched through ``.env``).
        ranks: how many ranked targets can be committed to (1..K).
    """

    def __init__(self, env: gym.Env, ranks: int = 1) -> None:
        inner: Any = env
        while not isinstance(inner, PredictorObservation):
            if not hasattr(inner, "env"):
                raise ValueError(
                    "BeliefRankActions needs a PredictorObservation inside: wrap the env in "
                    "PredictorObservation(env, predictor) first"
                )
            inner = inner.env
        k = inner.layout.n_targets
        if not 1 <= int(ranks) <= k:
            raise ValueError(f"ranks must be in 1..{k} (the layout's targets), got {ranks}")
        RecordConstructorArgs.__init__(self, ranks=int(ranks))
        gym.Wrapper.__init__(self, env)
        self.ranks = int(ranks)
        self._source = inner
        self._commitment = -1
        self.action_space = spaces.Discrete(1 + self.ranks)
        space = env.observation_space
        flag = spaces.Box(0.0, 1.0, (1,), np.float32)
        if isinstance(space, spaces.Dict):
            self.observation_space = spaces.Dict({**space.spaces, "committed_to_top": flag})
        else:  # a 1-D Box (PredictorObservation accepts nothing else)
            assert isinstance(space, spaces.Box) and space.dtype is not None
            low = np.concatenate([space.low, [0.0]]).astype(space.dtype)
            high = np.concatenate([space.high, [1.0]]).astype(space.dtype)
            self.observation_space = spaces.Box(low, high, dtype=space.dtype)

    def action(self, action: Any) -> int:
        """The env action (0 or target + 1) of the wrapped action `action`."""
        a = int(action)
        if not 0 <= a <= self.ranks:
            raise ValueError(f"action {action!r} not in {self.action_space} (0 = wait)")
        if a == 0:
            return 0
        order = np.argsort(-self._source.belief.probs, kind="stable")
        return int(order[a - 1]) + 1

    def _augment(self, obs: Any) -> Any:
        top = int(np.argmax(self._source.belief.probs))
        flag = np.array([float(self._commitment == top)], dtype=np.float32)
        if isinstance(self.observation_space, spaces.Dict):
            return {**obs, "committed_to_top": flag}
        return np.concatenate([np.asarray(obs), flag]).astype(self.observation_space.dtype)

    def reset(self, **kwargs: Any) -> tuple[Any, dict[str, Any]]:
        obs, info = self.env.reset(**kwargs)
        self._commitment = int(info.get("commitment", -1))
        return self._augment(obs), info

    def step(self, action: Any) -> tuple[Any, SupportsFloat, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = self.env.step(self.action(action))
        self._commitment = int(info.get("commitment", self._commitment))
        return self._augment(obs), reward, terminated, truncated, info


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


class RobotBelief(BaseParallelWrapper):
    """A PettingZoo ``ParallelEnv`` wrapper giving the robot a predictor's belief and
    belief-ranked actions, as `PredictorObservation` + `BeliefRankActions` do in the
    single-agent stack: the robot's (1-D ``Box``) observation gains the belief (K,), its top
    probability and its entropy (nats); its action is ``Discrete(2)``: 0 waits, 1 commits to the
    belief's top target. The predictor is fed the robot's ``info["sensor_frames"]``, so a robot
    policy acting on this observation is the same whichever agent is learning
    (`baselines.rl.marl.AgentView`).

    Args:
        par: a reach-envs parallel env (``reach_envs.parallel_env``).
        predictor: a fitted predictor for its layout (e.g. ``NearestDirection()``, which needs no
            training data and so does not favour the synthesized reaches of the scripted human).
    """

    def __init__(self, par: Any, predictor: Predictor) -> None:
        inner = getattr(par, "env", None)
        layout = getattr(getattr(inner, "unwrapped", None), "layout", None)
        if layout is None:
            raise ValueError("RobotBelief needs a reach-envs parallel env (it has no .env.layout)")
        base = par.observation_space("robot")
        if not isinstance(base, spaces.Box) or len(base.shape) != 1:
            raise ValueError(
                f"the robot's observation must be a 1-D Box (flatten=True), got {base}"
            )
        super().__init__(par)
        self.par, self.predictor, self.layout = par, predictor, layout
        k = layout.n_targets
        self._obs_space = belief_box(base, k)
        self._act_space = spaces.Discrete(2)
        self.possible_agents = list(par.possible_agents)
        self.metadata = getattr(par, "metadata", {})
        self.render_mode = getattr(par, "render_mode", None)
        self.probs = np.full(k, 1.0 / k)

    @property
    def agents(self) -> list[str]:
        return self.par.agents

    def observation_space(self, agent: str) -> spaces.Space:
        return self._obs_space if agent == "robot" else self.par.observation_space(agent)

    def action_space(self, agent: str) -> spaces.Space:
        return self._act_space if agent == "robot" else self.par.action_space(agent)

    def _feed(self, infos: Mapping[str, Any]) -> None:
        for f in frames_from_info(dict(infos.get("robot", {}))):
            self.probs = np.asarray(self.predictor.update(f).probs, dtype=np.float64)

    def _augment(self, obs: dict[str, Any]) -> dict[str, Any]:
        if "robot" in obs:
            extra = belief_features(self.probs)
            obs = {**obs, "robot": np.concatenate([obs["robot"], extra]).astype(np.float32)}
        return obs

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, Any], dict[str, Any]]:
        obs, infos = self.par.reset(seed=seed, options=options)
        self.probs = _reset_predictor(self.predictor, self.layout, dict(infos["robot"])).probs
        self._feed(infos)
        return self._augment(obs), infos

    def step(self, actions: Mapping[str, Any]) -> tuple[dict[str, Any], ...]:
        actions = dict(actions)
        if "robot" in actions:
            a = int(actions["robot"])
            if a not in (0, 1):
                raise ValueError(f"robot action {a!r} not in {self._act_space} (0 = wait)")
            actions["robot"] = 0 if a == 0 else int(np.argmax(self.probs)) + 1
        obs, rew, term, trunc, infos = self.par.step(actions)
        self._feed(infos)
        return self._augment(obs), rew, term, trunc, infos

    def render(self) -> Any:
        return self.par.render()

    def close(self) -> None:
        self.par.close()
