"""The online part of a task: commit policies in the task's env, replaying held-out reaches.

An episode replays one reach (the true motion drives the physics, the sensor's observation
feeds the predictor) and a policy commits; the env reports the decision time, whether the
commit was correct, conflicts, the return and the tolerance index (TI). A `Plan` fixes which
reaches and env seeds a seed's episodes use, so every predictor of a task meets the same
episodes (paired): the same test reaches, env seeds and sensor noise. The two reference
policies (never commit, the oracle) run on the same plan once per task seed and process.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from human_models.data import ReachDataset
from leaderboard.protocol.commit_score import Episode
from leaderboard.protocol.data import TaskData
from leaderboard.protocol.suites import Task
from leaderboard.trust.sandbox import SandboxedPredictor
from leaderboard.trust.seal import Seal

#: the commit policy of the predictors' episodes (recorded in the result)
POLICY = "baselines.wrappers.ThresholdCommit"
#: test episode e of seed s resets the env with seed ``s * ENV_SEED_STRIDE + e``
ENV_SEED_STRIDE = 100_003
#: validation episodes use env seeds from here on (never a test episode's)
VAL_SEED_BASE = 7_000_000_000


@dataclass(frozen=True)
class Plan:
    """Which reaches (indices into a dataset) and env seeds a seed's episodes replay."""

    reaches: tuple[int, ...]
    env_seeds: tuple[int, ...]


def spread(candidates: np.ndarray, n: int) -> np.ndarray:
    """`n` picks evenly spaced over `candidates`, cycling when there are fewer of them."""
    c = np.asarray(candidates)
    if c.size == 0 or n <= 0:
        return np.zeros(0, dtype=np.int64)
    laps = math.ceil(n / c.size)
    order = np.concatenate([c] * laps)
    return order[np.linspace(0, order.size - 1, n).round().astype(np.int64)]


def episode_plan(task: Task, data: TaskData, seed: int) -> Plan:
    """The paired test episodes of one seed: ``ceil(n_episodes / n_seeds)`` reaches of the
    primary protocol (the unseen people), evenly spread."""
    n = math.ceil(task.online.n_episodes / len(task.seeds))
    picks = spread(np.flatnonzero(data.primary), n)
    return Plan(
        tuple(int(i) for i in picks), tuple(seed * ENV_SEED_STRIDE + e for e in range(len(picks)))
    )


def val_plan(task: Task, data: TaskData, seed: int) -> Plan:
    """The validation episodes of one seed (tuning confirms its candidates on them)."""
    picks = spread(np.arange(len(data.val)), task.online.confirm_episodes)
    base = VAL_SEED_BASE + seed * ENV_SEED_STRIDE
    return Plan(tuple(int(i) for i in picks), tuple(base + e for e in range(len(picks))))


class ReplayOrLive:
    """The predictor a commit policy talks to, on the reaches of one dataset.

    The bins and assembly scenes are open loop (the person's motion does not depend on the
    robot), so an episode replaying reach i streams exactly the frames that the offline pass
    streamed: their recorded beliefs are served without calling the predictor again. The moment a
    frame differs (a handover re-targets the hand to the waiting gripper) the live sandboxed
    predictor is reset, fed the frames seen so far, and answers from then on.
    """

    def __init__(self, sb: SandboxedPredictor, traces: list[np.ndarray], reaches: ReachDataset):
        from baselines.base import frames_of

        self.sb = sb
        self.traces = traces
        self.frames = [frames_of(tr) for tr in reaches]
        self.targets = reaches.targets
        self._i = 0

    @property
    def uses_label(self) -> bool:
        return self.sb.uses_label

    def expect(self, i: int) -> None:
        """The next episode replays reach `i`."""
        self._i = int(i)

    def reset(
        self, layout: Any, *, start: int | None = None, prior: np.ndarray | None = None
    ) -> None:
        self.layout = layout
        self._args = (layout, start, prior)
        self._hist: list[Any] = []
        self._live = False

    def _go_live(self) -> None:
        layout, start, prior = self._args
        self.sb.reset(layout, start=start, prior=prior)
        if self.sb.uses_label:
            self.sb.set_label(int(self.targets[self._i]))
        for f in self._hist:
            self.sb.update(f)
        self._live = True

    def update(self, frame: Any) -> Any:
        from baselines.base import Belief

        j = len(self._hist)
        ref = self.frames[self._i]
        if (
            not self._live
            and j < len(ref)
            and abs(ref[j].t - float(frame.t)) < 1e-9
            and np.array_equal(ref[j].hand, np.asarray(frame.hand, float), equal_nan=True)
        ):
            self._hist.append(frame)
            return Belief(self.traces[self._i][j])
        if not self._live:
            self._go_live()
        self._hist.append(frame)
        return self.sb.update(frame)


def make_env(task: Task, truth: ReachDataset, observed: ReachDataset) -> Any:
    """The task's env replaying `truth` (its sensor's view `observed`, the same reaches): its
    scene's env id with the task's sensor on the reaches' layout; a layout drawn from the scene
    replaces the scene's, with the time limit of its own longest reach
    (`reach_envs.registration.episode_step_bound`)."""
    import gymnasium as gym

    import reach_envs  # noqa: F401 - registers the ids
    from human_models.layouts import get_layout
    from reach_envs.registration import episode_step_bound

    env_id = get_layout(task.layout).env_id
    if env_id is None:
        raise ValueError(f"layout {task.layout!r} has no env id: its task cannot run episodes")
    layout = truth.layout
    kwargs: dict[str, Any] = {"sensor": task.sensor, "human_source": truth, "observed": observed}
    if layout.env_id == env_id:
        return gym.make(env_id, **kwargs)
    steps = episode_step_bound(layout)
    return gym.make(env_id, layout=layout, max_episode_steps=steps, **kwargs)


def _episode(env: Any, policy: Any, reach: int, prior: Any, env_seed: int) -> dict:
    """Run one episode replaying the env's reach `reach` (with the task prior `prior`, if
    any); the env's final info plus ``reward`` (the return)."""
    options: dict[str, Any] = {"reach": reach}
    if prior is not None:
        options["task_prior"] = prior
    obs, info = env.reset(seed=env_seed, options=options)
    policy.reset(info)
    total, done = 0.0, False
    while not done:
        obs, r, term, trunc, info = env.step(int(policy(obs, info)))
        total += float(r)
        done = bool(term or trunc)
    return {**info, "reward": total}


Policy = Any  # reset(info) and __call__(obs, info) -> action
PolicyFor = Callable[[int], Policy]  # reach index -> the policy of its episode


def run_plan(
    env: Any, policy_for: PolicyFor, plan: Plan, priors: Sequence[np.ndarray] | None
) -> list[dict[str, Any]]:
    """The final infos (with ``reward``) of the episodes of `plan` in `env` (`make_env` of the
    reaches the plan indexes; `priors` their task priors, or None)."""
    out = []
    for i, env_seed in zip(plan.reaches, plan.env_seeds, strict=True):
        prior = None if priors is None else priors[i]
        out.append(_episode(env, policy_for(i), i, prior, env_seed))
    return out


class _Never:
    """Reference policy: never commit."""

    def reset(self, info: dict[str, Any]) -> None:
        pass

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        return 0


class _Oracle:
    """Reference policy: commit to the true target at the first step."""

    def __init__(self, target: int) -> None:
        self.target = int(target)

    def reset(self, info: dict[str, Any]) -> None:
        pass

    def __call__(self, obs: Any, info: dict[str, Any]) -> int:
        return self.target + 1


#: reference returns per (task, seed, seal) of this process: the same for every entry
_REFERENCES: dict[tuple[str, int, Seal | None], tuple[np.ndarray, np.ndarray]] = {}
#: most task seeds whose reference returns a process keeps
_MAX_REFERENCES = 16


def _reference_returns(task: Task, data: TaskData, seed: int) -> tuple[np.ndarray, np.ndarray]:
    plan = episode_plan(task, data, seed)
    env = make_env(task, data.test_truth, data.test)
    try:
        never = run_plan(env, lambda i: _Never(), plan, data.priors)
        targets = data.test.targets
        oracle = run_plan(env, lambda i: _Oracle(int(targets[i])), plan, data.priors)
    finally:
        env.close()
    return np.array([i["reward"] for i in never]), np.array([i["reward"] for i in oracle])


def references(
    task: Task, data: TaskData, seed: int, seal: Seal | None
) -> tuple[np.ndarray, np.ndarray]:
    """Per test episode of the seed's plan (`data` is the seed's, hidden seeds with `seal`):
    the returns of never committing and of the oracle, run once per process."""
    key = (json.dumps(task.to_dict(), sort_keys=True), int(seed), seal)
    if key not in _REFERENCES:
        if len(_REFERENCES) >= _MAX_REFERENCES:
            _REFERENCES.pop(next(iter(_REFERENCES)))
        _REFERENCES[key] = _reference_returns(task, data, seed)
    none, oracle = _REFERENCES[key]
    return none.copy(), oracle.copy()


def record(
    info: dict[str, Any], reach: int, seed: int, env_seed: int, r_none: float, r_oracle: float
) -> Episode:
    """The `Episode` of an env's final `info`."""
    dt_s = float(info.get("decision_time_s", -1.0))
    dfrac = float(info.get("decision_fraction", -1.0))
    committed = math.isfinite(dt_s) and dt_s >= 0  # the env reports -1: no commit
    return Episode(
        reach=reach,
        seed=seed,
        env_seed=env_seed,
        correct=float(bool(info.get("correct", False))),
        conflict=float(bool(info.get("conflict", False))),
        committed=float(committed),
        decision_time_s=dt_s if committed else math.nan,
        decision_fraction=dfrac if committed else math.nan,
        reward=float(info["reward"]),
        ti=float(info.get("ti", math.nan)),
        recommits=float(info.get("recommits", 0)),
        r_none=r_none,
        r_oracle=r_oracle,
    )


def paired_episodes(
    task: Task, data: TaskData, seed: int, seal: Seal | None, policy_for: PolicyFor
) -> list[Episode]:
    """The seed's paired test episodes under `policy_for`, with their reference returns."""
    plan = episode_plan(task, data, seed)
    r_none, r_oracle = references(task, data, seed, seal)
    env = make_env(task, data.test_truth, data.test)
    try:
        infos = run_plan(env, policy_for, plan, data.priors)
    finally:
        env.close()
    return [
        record(info, i, seed, es, float(n), float(o))
        for info, i, es, n, o in zip(
            infos, plan.reaches, plan.env_seeds, r_none, r_oracle, strict=True
        )
    ]
